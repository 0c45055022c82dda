"""Scenario loading and the station's exported ports (the DESIGN.md contract)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from tipdrake.errors import UsageError
from tipdrake.objects import models_dir
from tipdrake.station import (
    GetTippingSetup,
    LoadScenario,
    MakeStation,
    PushStartConfiguration,
    ResolveScenario,
    Scenario,
)

SCENARIOS = ["box", "heart", "flashlight", "monitor"]


@pytest.mark.parametrize("name", SCENARIOS + ["default"])
def test_scenario_files_load(name):
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / f"{name}.yaml"))
    assert scenario.object == ("box" if name == "default" else name)
    assert scenario.plant.time_step == 1e-3
    assert scenario.plant.discrete_contact_approximation == "sap"
    assert scenario.q0 is None if name == "default" else len(scenario.q0) == 6


@pytest.mark.parametrize("name", SCENARIOS)
def test_scenario_pivot_in_front_of_base_and_q0_is_push_pose(name):
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / f"{name}.yaml"))
    setup = GetTippingSetup(scenario)
    np.testing.assert_allclose(setup.pivot_point_W, [0.66, 0, 0], atol=1e-6)
    # The committed q0 is the IK push-start pose (finger horizontal, 10 mm behind the face).
    np.testing.assert_allclose(PushStartConfiguration(scenario), scenario.q0, atol=1e-3)


def test_load_overrides_and_noise_fields():
    scenario = LoadScenario(
        data="object: heart\nft_sensor: {rate_hz: 250, noise: {force_sd: 0.01}, seed: 3}\n"
    )
    assert scenario.object == "heart"
    noise = scenario.ft_sensor.noise_config()
    assert (scenario.ft_sensor.rate_hz, noise.force_sd, noise.bias) == (250, 0.01, 0.05)


def test_bad_scenario_is_a_usage_error():
    with pytest.raises(UsageError, match="bad scenario"):
        LoadScenario(data="no_such_field: 1\n")


def test_tamsi_is_refused():
    scenario = Scenario()
    scenario.plant.discrete_contact_approximation = "tamsi"
    with pytest.raises(UsageError, match="sap or lagged"):
        MakeStation(scenario)


def test_exported_ports():
    station = MakeStation(Scenario())
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert inputs == {"irb120.position", "ft_sensor.tare"}
    assert outputs == {
        "irb120.position_measured",
        "irb120.velocity_estimated",
        "irb120.state",
        "ft_sensor.wrench",
        "ft_sensor.wrench_true",
        "irb120.egm_fault",
        "ft_sensor.stale",
        "object.pose",
        "object.state",
        "contact_results",
    }
    assert station.GetInputPort("irb120.position").size() == 6
    assert station.GetOutputPort("ft_sensor.wrench").size() == 6
    assert station.GetOutputPort("object.state").size() == 13
    context = station.CreateDefaultContext()
    for name in ("irb120.egm_fault", "ft_sensor.stale"):  # a simulated link never faults
        assert station.GetOutputPort(name).Eval(context)[0] == 0.0


def test_automatic_placement_and_push_start():
    resolved = ResolveScenario(Scenario(object="monitor"))
    committed = LoadScenario(filename=str(models_dir() / "scenarios" / "monitor.yaml"))
    assert resolved.object_pose.x == pytest.approx(committed.object_pose.x, abs=1e-9)
    np.testing.assert_allclose(resolved.q0, committed.q0, atol=1e-3)
    yaw = 0.3
    setup = GetTippingSetup(Scenario(object="heart", push_yaw=yaw))
    np.testing.assert_allclose(
        setup.pivot_point_W, [0.66 * np.cos(yaw), 0.66 * np.sin(yaw), 0], atol=1e-9
    )


def test_custom_object_sdf_stands_on_the_table(tmp_path):
    path = tmp_path / "crate.sdf"
    path.write_text(
        """<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="crate"><link name="crate">
    <inertial><pose>0 0 0.08 0 0 0</pose><mass>0.8</mass>
      <inertia><ixx>0.003</ixx><iyy>0.003</iyy><izz>0.001</izz></inertia></inertial>
    <collision name="c"><pose>0 0 0.1 0 0 0</pose>
      <geometry><box><size>0.1 0.1 0.2</size></box></geometry>
      <drake:proximity_properties><drake:rigid_hydroelastic/>
        <drake:mu_dynamic>1.0</drake:mu_dynamic></drake:proximity_properties></collision>
  </link></model>
</sdf>
"""
    )
    scenario = ResolveScenario(Scenario(object=str(path)))
    assert GetTippingSetup(scenario).pivot_point_W[0] == pytest.approx(0.66)
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("irb120.position").FixValue(context, scenario.q0)
    X_WO0 = RigidTransform(station.GetOutputPort("object.pose").Eval(context))
    simulator.AdvanceTo(0.3)
    X_WO = station.GetOutputPort("object.pose").Eval(context)
    assert np.linalg.norm(X_WO.translation() - X_WO0.translation()) < 1e-4


def test_fingertip_mesh_resolution_re_meshes_the_fingertip():
    """The scenario's hint replaces the tool model's on the fingertip's proximity
    properties (SceneGraph re-meshes it); a non-positive hint is a usage error."""
    scenario = LoadScenario(data="fingertip_mesh_resolution: 0.012")
    station = MakeStation(scenario)
    plant = station.GetSubsystemByName("plant")
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    (finger,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("finger"))
    hint = inspector.GetProximityProperties(finger).GetProperty("hydroelastic", "resolution_hint")
    assert hint == pytest.approx(0.012)
    default = MakeStation(LoadScenario())
    plant0 = default.GetSubsystemByName("plant")
    (finger0,) = plant0.GetCollisionGeometriesForBody(plant0.GetBodyByName("finger"))
    props0 = default.GetSubsystemByName("scene_graph").model_inspector()
    assert props0.GetProximityProperties(finger0).GetProperty(
        "hydroelastic", "resolution_hint"
    ) == pytest.approx(0.004)
    with pytest.raises(UsageError, match="fingertip_mesh_resolution"):
        MakeStation(LoadScenario(data="fingertip_mesh_resolution: 0.0"))


FIXTURE = """
object: box
directives:
- add_model:
    name: fixture
    file: package://tipdrake_models/objects/box.sdf
- add_weld:
    parent: world
    child: fixture::box
    X_PC:
      translation: [0.95, 0.35, 0.0]
"""


def test_directives_add_models_to_the_simulated_scene_and_survive_a_yaml_round_trip():
    from pydrake.common.yaml import yaml_dump_typed

    scenario = LoadScenario(data=FIXTURE)
    assert len(scenario.directives) == 2
    station = MakeStation(scenario)
    plant = station.GetSubsystemByName("plant")
    assert plant.HasModelInstanceNamed("fixture")
    fixture = plant.GetBodyByName("box", plant.GetModelInstanceByName("fixture"))
    context = plant.CreateDefaultContext()
    np.testing.assert_allclose(
        fixture.EvalPoseInWorld(context).translation(), [0.95, 0.35, 0.0], atol=1e-12
    )
    # The process camera's worker rebuilds the scene from the scenario's YAML.
    again = LoadScenario(data=yaml_dump_typed(ResolveScenario(scenario)))
    assert [d.add_model.name for d in again.directives if d.add_model] == ["fixture"]


def test_default_yaml_lists_the_defaults():
    from pydrake.common.yaml import yaml_dump_typed

    listed = LoadScenario(filename=str(models_dir() / "scenarios" / "default.yaml"))
    assert yaml_dump_typed(listed) == yaml_dump_typed(Scenario())
