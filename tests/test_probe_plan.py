"""Planning a probe (tipdrake.probe_plan): every push is checked for reach, force, tipping
and eta before anything moves, and a face that cannot be pushed keeps its reason."""

import json
import math

import pytest

from tipdrake.cli import main
from tipdrake.commands.simulate import object_scenario
from tipdrake.control.safety_rules import SafetyConfig
from tipdrake.errors import UsageError
from tipdrake.probe_plan import parse_faces, plan_probe
from tipdrake.station import PlanarPose


def test_faces_are_parsed_and_bad_ones_named():
    assert parse_faces("-y, +y,-x") == ("-y", "+y", "-x")
    with pytest.raises(UsageError, match="unknown face '\\+q'"):
        parse_faces("-y,+q")
    with pytest.raises(UsageError, match="at least two different faces"):
        parse_faces("-y,-y")


def test_the_box_gets_three_faces_with_widths_between_its_opposite_edges():
    plan = plan_probe(object_scenario("box", "--object"))
    assert plan.refusal() == ""
    assert [f.face for f in plan.pushable] == ["-y", "+y", "-x"]
    for face in plan.pushable:
        assert face.eta == pytest.approx(0.1) and face.tool_tilt <= math.radians(30.0) + 1e-6
        assert face.scenario.q0 is not None
    (width,) = plan.widths(0.0)
    a, b = plan.pushable[width.i].setup, plan.pushable[width.j].setup
    # Opposite edges of the box lie its y size apart, along the first push.
    assert (width.i, width.j) == (0, 1)
    assert width.width == pytest.approx(abs(a.pivot_point_W[1] - b.pivot_point_W[1]))
    assert 0.05 < width.width < 0.3


def test_a_face_out_of_reach_is_reported_and_a_probe_without_two_opposite_faces_refused():
    plan = plan_probe(object_scenario("monitor", "--object"), placement=PlanarPose(x=0.5))
    reasons = {f.face: f.reason for f in plan.faces}
    assert "out of reach" in reasons["-y"] and "out of reach" in reasons["+y"]
    assert reasons["-x"] == ""
    assert plan.refusal().startswith("no two opposite faces can be pushed")
    assert "-y: out of reach (push start, tool cone 30 deg)" in plan.refusal()


def test_a_tilting_tool_and_a_quarter_turn_reach_all_three_faces_of_the_monitor():
    plan = plan_probe(object_scenario("monitor", "--object"))
    assert plan.refusal() == "" and len(plan.pushable) == 3
    assert plan.placement.yaw == pytest.approx(math.pi / 2)
    assert max(f.tool_tilt for f in plan.pushable) > math.radians(5.0)
    assert max(f.force for f in plan.pushable) < 0.8 * 30.0


def test_reach_is_checked_along_the_push_not_only_at_its_ends():
    """Turned a quarter at x 0.5 m, the monitor's front push is in reach at its start and at
    theta*, but not 27 mm in, where differential IK stalled in the loop; the plan's own
    placement avoids it."""
    scenario = object_scenario("monitor", "--object")
    plan = plan_probe(scenario, placement=PlanarPose(x=0.5, yaw=math.pi / 2))
    reasons = {f.face: f.reason for f in plan.faces}
    assert reasons["-x"].startswith("the push leaves the arm's reach 27 mm into its 215 mm")
    assert reasons["-y"] == reasons["+y"] == ""


def test_a_base_that_would_roll_sideways_is_not_pushed_on_that_face():
    """The heart's sides rest on one lobe each, beside the push line: pushed there it rolls
    (in the loop the slip check stopped it); its front tips about both lobes, its back
    about its point. Turned a quarter, those two are the faces pushed along y."""
    plan = plan_probe(object_scenario("heart", "--object"), placement=PlanarPose(x=0.5))
    reasons = {f.face: f.reason for f in plan.faces}
    assert "mm beside the push line and roll sideways" in reasons["-y"]
    assert "mm beside the push line and roll sideways" in reasons["+y"]
    assert reasons["-x"] == ""
    turned = plan_probe(object_scenario("heart", "--object"))
    assert turned.placement.yaw == pytest.approx(math.pi / 2)
    assert [f.face for f in turned.pushable] == ["-y", "+y"] and turned.refusal() == ""


def test_a_push_above_the_force_cap_is_refused_with_the_force_it_needs():
    safety = SafetyConfig(force_cap=5.0)
    plan = plan_probe(
        object_scenario("monitor", "--object"),
        ("-x", "+x"),
        placement=PlanarPose(x=0.5),
        safety=safety,
    )
    assert plan.faces[0].reason == "tip needs 7 N, cap 4 N"


def test_cli_plan_only_prints_the_plan_and_a_refusal_writes_nothing(tmp_path, capsys):
    out = tmp_path / "probe"
    argv = ["probe", "--object", "monitor", "--tool-cone", "0", "--plan-only", "--json"]
    code = main([*argv, "--out", str(out)])  # a horizontal tool reaches no side of it
    result = json.loads(capsys.readouterr().out)
    assert code == 1 and result["status"] == "refused"
    assert "no two opposite faces" in result["reason"]
    assert [f["pushed"] for f in result["plan"]["faces"]] == [False, False, True]
    assert not out.exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--faces", "-y,+q"], "unknown face"),
        (["--eta", "1.5"], "--eta"),
        (["--tool-cone", "80"], "--tool-cone 80"),
        (["--width-sd", "-1"], "--width-sd"),
        (["--object", "nothing.sdf"], "file not found"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path):
    assert main(["probe", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "o").exists()


BULGED_BOX = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="bulged_box">
    <link name="body">
      <inertial>
        <pose>0 0 0.1 0 0 0</pose>
        <mass>0.5</mass>
        <inertia><ixx>0.002</ixx><iyy>0.002</iyy><izz>0.001</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <collision name="box">
        <pose>0 0 0.1 0 0 0</pose>
        <geometry><box><size>0.08 0.08 0.2</size></box></geometry>
      </collision>
      <collision name="bulge">
        <pose>0 -0.03 0.18 0 0 0</pose>
        <geometry><sphere><radius>0.025</radius></sphere></geometry>
      </collision>
    </link>
  </model>
</sdf>
"""


def test_a_face_curved_where_the_finger_pushes_is_not_pushed(tmp_path):
    sdf = tmp_path / "bulged_box.sdf"
    sdf.write_text(BULGED_BOX)
    base = object_scenario(str(sdf), "--object")
    plan = plan_probe(base, ("-y", "+y"), placement=PlanarPose(x=0.45))
    reasons = {f.face: f.reason for f in plan.faces}
    assert reasons["-y"].startswith("the face is curved where the finger pushes")
    assert reasons["+y"] == ""
