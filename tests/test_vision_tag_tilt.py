"""TagTilt LeafSystem fed with synthetic images (no station)."""

import math

import cv2
import numpy as np
import pytest
from pydrake.common.value import AbstractValue, Value
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource, LogVectorOutput
from pydrake.systems.sensors import ImageRgba8U

from tipdrake.systems.tag_tilt import TagTilt
from tipdrake.vision.detection import TagDetector
from tipdrake.vision.intrinsics import CameraIntrinsics
from tipdrake.vision.render import render_target, tag36h11_target, tilted_pose

DEG = math.pi / 180
CAMERA = CameraIntrinsics(640, 480, 1000.0, 1000.0, 319.5, 239.5)
TAG_SIZE = 0.04
R_CT0 = np.eye(3)
P_CT0 = np.array([0.02, -0.01, 0.6])
AXIS_C = np.array([0.0, 0.0, 1.0])
PIVOT_C = P_CT0 + [0.05, 0.10, 0.0]


def _rgba(theta: float | None, seed: int) -> ImageRgba8U:
    """Rendered frame at tilt theta (rad), or an empty scene when theta is None."""
    rng = np.random.default_rng(seed)
    if theta is None:
        gray = np.clip(rng.normal(128, 2, (480, 640)), 0, 255).astype(np.uint8)
    else:
        R, p = tilted_pose(R_CT0, P_CT0, AXIS_C, PIVOT_C, theta)
        gray = render_target(tag36h11_target(TAG_SIZE), CAMERA, R, p, rng=rng)
    image = ImageRgba8U(640, 480)
    image.mutable_data[:] = cv2.cvtColor(gray, cv2.COLOR_GRAY2RGBA)
    return image


class _ImageSchedule(LeafSystem):
    """Test source: a fixed image per time window, like a camera watching a scripted scene."""

    def __init__(self, windows: list[tuple[float, ImageRgba8U]]):
        super().__init__()
        self._windows = windows
        self.DeclareAbstractOutputPort(
            "camera0.rgb_image", lambda: Value[ImageRgba8U](640, 480), self._calc
        )

    def _calc(self, context, output):
        t = context.get_time()
        image = [img for start, img in self._windows if t >= start - 1e-9][-1]
        output.set_value(image)


def _run(source_system, tag_tilt, duration):
    builder = DiagramBuilder()
    source = builder.AddSystem(source_system)
    tilt = builder.AddSystem(tag_tilt)
    builder.Connect(source.get_output_port(), tilt.GetInputPort("camera0.rgb_image"))
    names = ("theta", "tag_visible", "tilt_age", "tag_rotvec")
    loggers = {n: LogVectorOutput(tilt.GetOutputPort(n), builder, 1 / 60) for n in names}
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    times = loggers["theta"].FindLog(context).sample_times()
    return times, {n: logger.FindLog(context).data() for n, logger in loggers.items()}


def test_constant_tilted_image_with_given_rest_pose():
    rest = TagDetector(CAMERA, TAG_SIZE).find(_rgba(0.0, seed=1).data, 0)
    tilt = TagTilt(CAMERA, TAG_SIZE, axis_C=AXIS_C, rest_R_CT=rest.R_CT)
    source = ConstantValueSource(AbstractValue.Make(_rgba(12 * DEG, seed=2)))
    times, data = _run(source, tilt, 0.2)
    after_first_frame = times > 1e-9
    assert np.all(np.abs(data["theta"][0, after_first_frame] - 12 * DEG) < 0.3 * DEG)
    assert np.all(data["tag_visible"][0, after_first_frame] == 1.0)
    assert np.all(data["tilt_age"][0, after_first_frame] < 1 / 30 + 1e-9)
    assert data["tilt_age"][0, 0] == math.inf  # before the first frame: never seen


def test_rest_tilt_dropout_and_recovery_reach_the_outputs():
    windows = [
        (0.0, _rgba(0.0, seed=3)),  # at rest: the first 5 frames become the rest pose
        (0.3, _rgba(10 * DEG, seed=4)),
        (0.6, _rgba(None, seed=5)),  # the tag leaves the view
        (1.0, _rgba(10 * DEG, seed=6)),
    ]
    # The scripted scene steps by 10 deg between two frames: allow that rate (6 rad/s).
    tilt = TagTilt(CAMERA, TAG_SIZE, axis_C=AXIS_C, rate_hz=30.0, max_rate=6.0)
    times, data = _run(_ImageSchedule(windows), tilt, 1.2)
    theta, visible, age = data["theta"][0], data["tag_visible"][0], data["tilt_age"][0]

    def window(t0, t1):  # logged samples that see frames taken inside [t0, t1)
        return (times > t0 + 1 / 30 + 1e-6) & (times < t1)

    assert np.all(np.abs(theta[window(0.0, 0.3)]) < 0.3 * DEG)
    assert np.all(np.abs(theta[window(0.3, 0.6)] - 10 * DEG) < 0.3 * DEG)
    gone = window(0.6, 1.0)
    assert np.all(visible[gone] == 0.0)
    assert np.all(np.isnan(data["tag_rotvec"][:, gone]))
    assert np.all(np.abs(theta[gone] - 10 * DEG) < 0.3 * DEG)  # held, flagged stale
    # The age grows with time while the tag is gone: last good frame at t = 0.6 - 1/30.
    np.testing.assert_allclose(age[gone], times[gone] - (0.6 - 1 / 30), atol=1 / 30 + 1e-6)
    assert age[gone].max() > 0.35
    back = window(1.0, 1.2)
    assert np.all(visible[back] == 1.0) and np.all(age[back] < 1 / 30 + 1e-6)
    assert np.all(np.abs(theta[back] - 10 * DEG) < 0.3 * DEG)


def test_pivot_axis_in_world_with_camera_pose():
    X_WC = RigidTransform(RotationMatrix.MakeXRotation(-math.pi / 2), [0.5, -0.6, 0.1])
    tilt = TagTilt(CAMERA, TAG_SIZE, axis_W=[0.0, 1.0, 0.0], X_WC=X_WC)
    np.testing.assert_allclose(tilt.tracker_config.axis_C, [0.0, 0.0, 1.0], atol=1e-12)
    with pytest.raises(ValueError, match="axis_C, or as axis_W together with X_WC"):
        TagTilt(CAMERA, TAG_SIZE, axis_W=[0.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="axis_C, or as axis_W"):
        TagTilt(CAMERA, TAG_SIZE)
