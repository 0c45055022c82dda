"""A plain user SDF (no Drake tags, no tag visual) just works: the station gives its
collision geometry rigid hydroelastic contact and a friction and its camera-side face a
tag, `simulate` says so and reads the tilt from camera0, and the estimate is accurate."""

from __future__ import annotations

import json

import pytest

from tipdrake.cli import main
from tipdrake.station import LoadScenario, MakeStation

# A 0.66 kg, 0.09 x 0.14 x 0.29 m box of uniform density, as a CAD exporter writes it.
PLAIN = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="plain_box"><link name="body">
    <inertial><pose>0 0 0.145 0 0 0</pose><mass>0.66</mass>
      <inertia><ixx>0.005704</ixx><iyy>0.005071</iyy><izz>0.001524</izz>
        <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    <collision name="hull"><pose>0 0 0.145 0 0 0</pose>
      <geometry><box><size>0.09 0.14 0.29</size></box></geometry></collision>
    <visual name="look"><pose>0 0 0.145 0 0 0</pose>
      <geometry><box><size>0.09 0.14 0.29</size></box></geometry></visual>
  </link></model>
</sdf>
"""


@pytest.fixture
def plain_sdf(tmp_path):
    path = tmp_path / "plain_box.sdf"
    path.write_text(PLAIN)
    return path


def test_a_plain_sdf_gets_rigid_hydroelastic_contact_and_a_friction(plain_sdf):
    scenario = LoadScenario()
    scenario.object = str(plain_sdf)
    station = MakeStation(scenario)
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    (hull,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("body"))
    props = inspector.GetProximityProperties(hull)
    assert props.HasProperty("hydroelastic", "compliance_type")
    assert props.HasProperty("material", "coulomb_friction")


def test_vision_tilt_on_an_object_too_low_for_a_tag_is_bad_input(tmp_path, capsys):
    slab = tmp_path / "slab.sdf"
    slab.write_text(PLAIN.replace("0.29", "0.04").replace("0.145", "0.02"))
    assert main(["simulate", "--object", str(slab), "--tilt", "vision"]) == 2
    err = capsys.readouterr().err.strip()
    assert "camera0 can see no tag" in err and "--tilt truth" in err and "\n" not in err


@pytest.mark.slow
def test_a_plain_sdf_simulates_with_the_stations_tag_and_is_accurate(plain_sdf, capsys):
    code = main(["simulate", "--object", str(plain_sdf), "--eta", "0.5", "--json"])
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert code == 0, result
    assert "the station adds tag36h11 #0" in captured.err
    assert result["status"] == "ok" and not result["toppled"]
    for key in ("mass", "z_c"):
        assert abs(result["rel_error"][key]) < 0.03, result["rel_error"]
