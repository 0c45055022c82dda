"""The IRB120 + tool model against the facts in irb120.md (offsets, limits, tool geometry)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from tipdrake.hardware.irb120_limits import (
    JOINT_LOWER_RAD,
    JOINT_MAX_SPEED_RAD_S,
    JOINT_UPPER_RAD,
    NUM_JOINTS,
)
from tipdrake.station import GetToolMass, MakeArmPlant, Scenario

# irb120.md: joint offset (parent -> child), axis, lower, upper, max speed.
JOINTS = [
    ((0, 0, 0), "z", -2.87979, 2.87979, 4.36332),
    ((0, 0, 0.290), "y", -1.91986, 1.91986, 4.36332),
    ((0, 0, 0.270), "y", -1.91986, 1.22173, 4.36332),
    ((0, 0, 0.070), "x", -2.79253, 2.79253, 5.58505),
    ((0.302, 0, 0), "y", -2.094395, 2.094395, 5.58505),
    ((0.072, 0, 0), "x", -6.98132, 6.98132, 7.33038),
]
BASE_Z = 0.035  # robot base above the table top (W origin)
FLANGE_TO_FINGERTIP = 0.19


def _rotation(axis: str, angle: float) -> RotationMatrix:
    return {
        "x": RotationMatrix.MakeXRotation,
        "y": RotationMatrix.MakeYRotation,
        "z": RotationMatrix.MakeZRotation,
    }[axis](angle)


def _flange_pose_from_table(q: np.ndarray) -> RigidTransform:
    X = RigidTransform([0, 0, BASE_Z])
    for (offset, axis, *_), qi in zip(JOINTS, q, strict=True):
        X = X @ RigidTransform(np.array(offset, dtype=float)) @ RigidTransform(_rotation(axis, qi))
    return X


@pytest.fixture(scope="module")
def arm():
    plant, fingertip = MakeArmPlant(Scenario())
    return plant, fingertip, plant.CreateDefaultContext()


@pytest.mark.parametrize(
    "q",
    [
        np.zeros(6),
        np.array([0.0, 0.547, 0.775, 0.0, -1.322, 0.0]),
        np.array([0.4, -0.3, 0.6, 1.1, -0.8, 2.0]),
    ],
    ids=["zero", "push_box", "generic"],
)
def test_forward_kinematics_matches_irb120_offsets(arm, q):
    plant, fingertip, context = arm
    plant.SetPositions(context, q)
    X_W6 = plant.GetFrameByName("link_6").CalcPoseInWorld(context)
    expected = _flange_pose_from_table(q)
    np.testing.assert_allclose(X_W6.translation(), expected.translation(), atol=1e-9)
    np.testing.assert_allclose(X_W6.rotation().matrix(), expected.rotation().matrix(), atol=1e-9)
    # The tool points along the flange x axis; the ball centre is 0.19 m out.
    p_WF = fingertip.CalcPoseInWorld(context).translation()
    p_expected = expected.multiply([FLANGE_TO_FINGERTIP, 0, 0])
    np.testing.assert_allclose(p_WF, p_expected, atol=1e-9)


def test_zero_configuration_reaches_forward():
    plant, fingertip = MakeArmPlant(Scenario())
    p = fingertip.CalcPoseInWorld(plant.CreateDefaultContext()).translation()
    np.testing.assert_allclose(p, [0.374 + 0.19, 0, 0.035 + 0.63], atol=1e-12)


def test_joint_limits_and_speeds(arm):
    plant, *_ = arm
    for i, (_, _, lower, upper, speed) in enumerate(JOINTS, start=1):
        joint = plant.GetJointByName(f"joint_{i}")
        assert joint.position_lower_limits()[0] == pytest.approx(lower)
        assert joint.position_upper_limits()[0] == pytest.approx(upper)
        assert joint.velocity_upper_limits()[0] == pytest.approx(speed)
    assert plant.num_actuators() == 6


def test_hardware_limits_match_the_model(arm):
    """tipdrake.hardware keeps its own copy of the limits (the EGM side is Drake-free and
    clamps every target to them): it must be the model's, joint by joint."""
    plant, *_ = arm
    joints = [plant.GetJointByName(f"joint_{i}") for i in range(1, NUM_JOINTS + 1)]
    lower = [j.position_lower_limits()[0] for j in joints]
    upper = [j.position_upper_limits()[0] for j in joints]
    speed = [j.velocity_upper_limits()[0] for j in joints]
    np.testing.assert_allclose(JOINT_LOWER_RAD, lower, rtol=0, atol=1e-9)
    np.testing.assert_allclose(JOINT_UPPER_RAD, upper, rtol=0, atol=1e-9)
    np.testing.assert_allclose(JOINT_MAX_SPEED_RAD_S, speed, rtol=0, atol=1e-9)


def test_sensor_frame_and_tool_mass(arm):
    plant, fingertip, context = arm
    sensor = plant.GetFrameByName("ft_sensor")
    X_SF = fingertip.CalcPose(context, sensor)
    np.testing.assert_allclose(X_SF.translation(), [0, 0, FLANGE_TO_FINGERTIP], atol=1e-12)
    # Sensor z is the flange x axis (tool0 convention).
    X_6S = sensor.CalcPose(context, plant.GetFrameByName("link_6"))
    np.testing.assert_allclose(X_6S.rotation().col(2), [1, 0, 0], atol=1e-12)
    tool_mass = sum(plant.GetBodyByName(n).default_mass() for n in ("ft_sensor", "finger"))
    assert tool_mass == pytest.approx(0.255 + 0.066)
    assert GetToolMass() == pytest.approx(tool_mass)  # what trial logs carry as tool_mass
    # The directives' weld (tipdrake.station.directives.ArmDirectives): its reaction is the
    # sensor's reading.
    weld = plant.GetJointByName("link_6_welds_to_ft_sensor")
    assert weld.type_name() == "weld" and weld.parent_body().name() == "link_6"
