"""The station's scene as Drake model directives: a scenario may spell the arm, tool, table
and object as directives or with the named fields, and both load to the same scenario."""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from tipdrake.errors import UsageError
from tipdrake.objects import models_dir
from tipdrake.station import (
    STATION_MODELS,
    LoadScenario,
    MakeStation,
    PlanarPose,
    Scenario,
    StationDirectives,
)
from tipdrake.station.directives import ReadStationDirectives

NAMED_BOX = """
object: box
object_pose: {x: 0.6138, y: 0.0, yaw: 0.0}
q0: [0.0, 0.547332, 0.775065, 0.0, -1.322296, 0.0]
"""


def test_the_shipped_box_scenario_spelled_as_directives_loads_as_its_named_form():
    spelled = LoadScenario(filename=str(models_dir() / "scenarios" / "box.yaml"))
    assert yaml_dump_typed(spelled) == yaml_dump_typed(LoadScenario(data=NAMED_BOX))
    assert spelled.directives == []


def test_station_directives_read_back_into_the_named_fields_they_came_from():
    scenario = Scenario(
        object="flashlight",
        object_pose=PlanarPose(x=0.55, y=-0.08, yaw=0.4),
        table_center=PlanarPose(x=0.45, y=0.02, yaw=0.1),
        table_top_z=0.01,
    )
    scenario.robot_base.translation = np.array([0.01, -0.02, 0.04])
    spelled = Scenario(directives=StationDirectives(scenario))
    again = LoadScenario(data=yaml_dump_typed(spelled))
    assert again.object == "flashlight"
    for got, want in (
        (again.object_pose, scenario.object_pose),
        (again.table_center, scenario.table_center),
    ):
        np.testing.assert_allclose([got.x, got.y, got.yaw], [want.x, want.y, want.yaw], atol=1e-12)
    assert again.table_top_z == pytest.approx(0.01, abs=1e-12)
    np.testing.assert_allclose(
        again.robot_base.GetDeterministicValue().translation(), [0.01, -0.02, 0.04], atol=1e-12
    )
    names = [d.add_model.name for d in StationDirectives(scenario) if d.add_model]
    assert names == list(STATION_MODELS)


# A box whose body frame sits 20 mm off its model frame along x, as a CAD exporter may write.
OFFSET_BODY = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="offset"><link name="body"><pose>0.02 0 0 0 0 0</pose>
    <inertial><pose>0 0 0.1 0 0 0</pose><mass>0.5</mass>
      <inertia><ixx>0.002</ixx><iyy>0.002</iyy><izz>0.001</izz>
        <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
    <collision name="hull"><pose>0 0 0.1 0 0 0</pose>
      <geometry><box><size>0.08 0.08 0.2</size></box></geometry></collision>
  </link></model>
</sdf>
"""


def test_an_sdf_object_directive_gives_its_body_pose_or_none(tmp_path):
    sdf = tmp_path / "offset.sdf"
    sdf.write_text(OFFSET_BODY)
    placed = f"""
directives:
- add_model:
    name: object
    file: {sdf.as_uri()}
    default_free_body_pose:
      body: {{translation: [0.62, 0.01, 0.3], rotation: !Rpy {{deg: [0, 0, 90]}}}}
"""
    scenario = LoadScenario(data=placed)
    assert scenario.object == str(sdf)
    # The body's pose, less its offset in the model frame: the model frame's.
    pose = scenario.object_pose
    np.testing.assert_allclose([pose.x, pose.y, pose.yaw], [0.62, -0.01, np.pi / 2], atol=1e-12)
    plant = MakeStation(scenario).GetSubsystemByName("plant")
    body = plant.GetBodyByName("body", plant.GetModelInstanceByName("object"))
    X_WB = body.EvalPoseInWorld(plant.CreateDefaultContext())
    np.testing.assert_allclose(X_WB.translation()[:2], [0.62, 0.01], atol=1e-12)
    automatic = LoadScenario(
        data=f"directives:\n- add_model: {{name: object, file: {sdf.as_uri()}}}"
    )
    assert automatic.object == str(sdf) and automatic.object_pose is None


def test_an_object_path_with_a_space_builds_and_reads_back(tmp_path):
    """Drake reads a file:// URL's path verbatim, so the directive keeps the space."""
    folder = tmp_path / "my objects"
    folder.mkdir()
    sdf = folder / "offset.sdf"
    sdf.write_text(OFFSET_BODY)
    scenario = LoadScenario(data=f"object: {sdf}")
    scenario.camera.enabled = False
    plant = MakeStation(scenario).GetSubsystemByName("plant")
    assert plant.HasModelInstanceNamed("object")
    (directive,) = [
        d for d in StationDirectives(scenario) if d.add_model and d.add_model.name == "object"
    ]
    assert directive.add_model.file == f"file://{sdf}"
    assert ReadStationDirectives([directive]).object == str(sdf)


def test_a_station_built_from_directives_rests_the_object_on_the_table():
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / "box.yaml"))
    station = MakeStation(scenario)
    plant = station.GetSubsystemByName("plant")
    context = plant.CreateDefaultContext()
    box = plant.GetBodyByName("box", plant.GetModelInstanceByName("object"))
    X_WB = box.EvalPoseInWorld(context)
    assert X_WB.translation()[0] == pytest.approx(0.6138)
    assert abs(X_WB.translation()[2]) < 1e-3  # lowered onto the table, whatever z it was given
    assert station.HasOutputPort("ft_sensor.wrench")


def _with(*directives: str) -> str:
    return "directives:\n" + "".join(directives)


ARM = "- add_model: {name: irb120, file: package://tipdrake_models/irb120/irb120.sdf}\n"
ARM_WELD = "- add_weld: {parent: world, child: irb120::base, X_PC: {translation: [0, 0, 0.03]}}\n"
TOOL = "- add_model: {name: tool, file: package://tipdrake_models/irb120/tool.sdf}\n"


@pytest.mark.parametrize(
    "data, message",
    [
        (_with(ARM), "the irb120 model is added but not welded"),
        (_with(ARM_WELD), "the irb120 model is welded but not added"),
        (
            _with("- add_model: {name: tool, file: package://tipdrake_models/objects/box.sdf}\n"),
            "the tool model is the station's own",
        ),
        (
            _with(
                TOOL,
                "- add_weld: {parent: irb120::link_6, child: tool::ft_sensor, X_PC: {}}\n",
            ),
            "must be welded to irb120::link_6",
        ),
        (_with(ARM, ARM, ARM_WELD), "added twice"),
        (
            _with(
                "- add_model:\n    name: object\n    file: package://tipdrake_models/objects/box.sdf\n"
                "    default_free_body_pose:\n      box: {rotation: !Rpy {deg: [10, 0, 0]}}\n"
            ),
            "the object must be turned about z only",
        ),
        (
            _with("- add_model: {name: object, file: /tmp/box.sdf}\n"),
            "the object's file must be a package://tipdrake_models/ or file:// URL",
        ),
        (
            _with(
                "- add_model: {name: table, file: package://tipdrake_models/objects/table.sdf}\n",
                "- add_weld:\n    parent: world\n    child: table::table\n"
                "    X_PC: {rotation: !Rpy {deg: [0, 5, 0]}}\n",
            ),
            "the table must be turned about z only",
        ),
    ],
)
def test_bad_station_directives_are_one_line_usage_errors(data, message):
    with pytest.raises(UsageError, match=message) as raised:
        LoadScenario(data=data)
    assert "\n" not in str(raised.value) and str(raised.value).startswith("scenario data: ")


def test_other_directives_pass_through_untouched():
    spelled = LoadScenario(filename=str(models_dir() / "scenarios" / "box.yaml"))
    fixture = StationDirectives(Scenario(object="heart"))[-1]  # the object: a model like any
    fixture.add_model.name = "second_box"
    found = ReadStationDirectives([*StationDirectives(spelled), fixture])
    assert found.others == [fixture] and found.object == "box"


def test_a_fixture_may_weld_to_the_stations_table():
    data = """
directives:
- add_model: {name: stop, file: package://tipdrake_models/objects/box.sdf}
- add_weld:
    parent: table::table
    child: stop::box
    X_PC: {translation: [0.6, 0.3, 0.0]}
"""
    scenario = LoadScenario(data=data)
    assert [d.add_model.name for d in scenario.directives if d.add_model] == ["stop"]
    plant = MakeStation(scenario).GetSubsystemByName("plant")
    stop = plant.GetBodyByName("box", plant.GetModelInstanceByName("stop"))
    X_WS = stop.EvalPoseInWorld(plant.CreateDefaultContext())
    np.testing.assert_allclose(X_WS.translation(), [1.0, 0.3, 0.0], atol=1e-12)  # table at x 0.4
