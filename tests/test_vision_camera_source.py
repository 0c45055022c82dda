"""Hardware camera source: a recorded video and a fake live camera through Drake."""

import math
import threading
import time

import cv2
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from tipdrake.errors import UsageError
from tipdrake.hardware.camera_source import CameraSource
from tipdrake.systems.tag_tilt import TagTilt
from tipdrake.vision.intrinsics import CameraIntrinsics, save_camera_yaml
from tipdrake.vision.render import render_target, tag36h11_target, tilted_pose

DEG = math.pi / 180
CAMERA = CameraIntrinsics(640, 480, 1000.0, 1000.0, 319.5, 239.5)
TAG_SIZE = 0.04
P_CT0 = np.array([0.02, -0.01, 0.6])
PIVOT_C = P_CT0 + [0.05, 0.10, 0.0]


def _frame_bgr(theta: float, rng) -> np.ndarray:
    R, p = tilted_pose(np.eye(3), P_CT0, [0, 0, 1], PIVOT_C, theta)
    gray = render_target(tag36h11_target(TAG_SIZE), CAMERA, R, p, rng=rng)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


@pytest.fixture
def video(tmp_path):
    """A 30 fps lossless (FFV1) recording: 6 frames at rest, then a ramp to 9 deg at 0.5 deg
    per frame. Lossless, because this checks the pipeline; MJPG's block artifacts alone
    biased theta by about -0.15 deg in the same sequence."""
    path = tmp_path / "tilt.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (640, 480))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write FFV1 video")
    rng = np.random.default_rng(7)
    tilts = [0.0] * 6 + [0.5 * DEG * k for k in range(1, 19)]
    for theta in tilts:
        writer.write(_frame_bgr(theta, rng))
    writer.release()
    reader = cv2.VideoCapture(str(path))
    readable = reader.isOpened() and reader.read()[0]
    reader.release()
    if not readable:
        pytest.skip("this OpenCV build cannot read back FFV1 video")
    return path, np.array(tilts)


def test_recorded_video_through_tag_tilt_then_end_of_file(video, tmp_path):
    path, tilts = video
    calibration = tmp_path / "camera.yaml"
    save_camera_yaml(calibration, CAMERA)
    builder = DiagramBuilder()
    source = builder.AddSystem(CameraSource(str(path), calibration, rate_hz=30.0))
    tilt = builder.AddSystem(TagTilt(source.intrinsics, TAG_SIZE, axis_C=[0, 0, 1]))
    builder.Connect(source.GetOutputPort("camera0.rgb_image"), tilt.get_input_port())
    # Sample just after each camera tick (TagTilt sees the frame the source took then).
    log_theta = LogVectorOutput(tilt.GetOutputPort("theta"), builder, 1 / 30)
    log_visible = LogVectorOutput(tilt.GetOutputPort("tag_visible"), builder, 1 / 30)
    simulator = Simulator(builder.Build())
    n_frames = len(tilts)
    simulator.AdvanceTo((n_frames + 3) / 30 + 1e-3)
    source.close()
    context = simulator.get_context()
    theta = log_theta.FindLog(context).data()[0]
    visible = log_visible.FindLog(context).data()[0]
    # Logged sample k+1 sees the frame of tick k (source and TagTilt tick together, so
    # TagTilt reads the image the source held before its own update: one frame of delay).
    measured = theta[2 : n_frames + 1]
    np.testing.assert_allclose(measured, tilts[: n_frames - 1], atol=0.3 * DEG)
    assert np.all(visible[2 : n_frames + 1] == 1.0)
    assert visible[-1] == 0.0  # past the end of the file: black frames, tag not visible
    assert source.frames_delivered == n_frames and source.frames_missed >= 1


class _FakeLiveCamera:
    """Delivers a frame every 5 ms until `stall` is set, then fails every read."""

    def __init__(self, frame: np.ndarray):
        self.frame = frame
        self.stall = threading.Event()
        self.released = False
        self.reads = 0

    def isOpened(self):
        return True

    def set(self, prop, value):
        return True

    def read(self):
        time.sleep(0.005)
        self.reads += 1
        return (False, None) if self.stall.is_set() else (True, self.frame)

    def release(self):
        self.released = True


def test_live_camera_newest_frame_then_stall_gives_black_frames():
    frame = _frame_bgr(0.0, np.random.default_rng(8))
    camera = _FakeLiveCamera(frame)
    source = CameraSource(0, CAMERA, rate_hz=30.0, capture=camera, max_frame_age=0.1)
    try:
        simulator = Simulator(source)
        simulator.set_target_realtime_rate(1.0)
        context = simulator.get_context()
        port = source.GetOutputPort("camera0.rgb_image")
        time.sleep(0.05)  # let the reader thread get its first frame
        simulator.AdvanceTo(0.2)
        image = port.Eval(context).data
        np.testing.assert_array_equal(image[:, :, :3], cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
        camera.stall.set()
        simulator.AdvanceTo(0.5)  # 0.3 s of stalled camera >> max_frame_age
        assert np.all(port.Eval(context).data[:, :, :3] == 0)
        assert source.frames_missed >= 3 and source.frames_delivered >= 3
    finally:
        source.close()
    assert camera.released
    reads = camera.reads
    time.sleep(0.05)
    assert camera.reads == reads  # the reader thread has stopped


def test_frames_are_undistorted_and_checked_against_the_calibration():
    distorted = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5, (-0.3, 0.1, 0, 0, 0))
    wrong_size = _FakeLiveCamera(np.zeros((240, 320, 3), np.uint8))
    source = CameraSource("video.avi", distorted, capture=wrong_size, live=False)
    assert not source.intrinsics.has_distortion and source.intrinsics.fx == 600.0
    with pytest.raises(UsageError, match="does not match the calibration"):
        Simulator(source).AdvanceTo(0.05)
    source.close()


def test_unopenable_source_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match="cannot open camera source"):
        CameraSource(str(tmp_path / "missing.avi"), CAMERA)
