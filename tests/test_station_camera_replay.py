"""The optional camera sees the object's tag along the pivot axis; runs replay offline."""

import numpy as np
import pupil_apriltags
import pytest
from pydrake.systems.analysis import Simulator

from tipdrake.objects import TAG_ID, TAG_SIZE
from tipdrake.replay import StartHeadlessMeshcat, StartRecording, WriteReplayHtml
from tipdrake.station import CameraIntrinsics, MakeStation, ResolveScenario, Scenario


def _station_at_rest(scenario, meshcat=None):
    station = MakeStation(scenario, meshcat=meshcat)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("irb120.position").FixValue(context, scenario.q0)
    return station, simulator, context


def test_camera_sees_the_tag_along_the_pivot_axis():
    scenario = ResolveScenario(Scenario())
    scenario.camera.enabled = True
    station, simulator, context = _station_at_rest(scenario)
    simulator.AdvanceTo(0.05)
    image = station.GetOutputPort("camera0.rgb_image").Eval(context)
    assert (image.width(), image.height()) == (640, 480)
    gray = np.asarray(image.data)[:, :, :3].mean(axis=2).astype(np.uint8)
    fx, fy, cx, cy = CameraIntrinsics(scenario.camera)
    assert fy == pytest.approx(1000.0)
    detections = pupil_apriltags.Detector(families="tag36h11").detect(
        gray, estimate_tag_pose=True, camera_params=(fx, fy, cx, cy), tag_size=TAG_SIZE
    )
    assert [d.tag_id for d in detections] == [TAG_ID]
    # Tag centred in the image, facing the camera, 0.6 m away (the plate's front face).
    np.testing.assert_allclose(detections[0].pose_t.ravel(), [0, 0, 0.5995], atol=3e-3)
    normal_C = detections[0].pose_R[:, 2]
    assert abs(normal_C[2]) > np.cos(np.radians(2))


def test_replay_html_is_written(tmp_path):
    meshcat = StartHeadlessMeshcat()
    scenario = ResolveScenario(Scenario())
    station, simulator, _ = _station_at_rest(scenario, meshcat=meshcat)
    StartRecording(station)
    simulator.AdvanceTo(0.1)
    path = WriteReplayHtml(station, meshcat, tmp_path / "run" / "replay.html")
    text = path.read_text()
    assert path.stat().st_size > 10_000 and "<html" in text.lower()
