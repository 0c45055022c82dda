"""camera0 rendered in a worker process (renderer "process") against the inline renderer.

The two must be the same camera: same images of the same state (pixel-identical), the same
schedule (frame i captured at i / rate, output output_delay later, image_time = capture
time), and the worker must never outlive its station or hang the simulation.
"""

import math
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from tipdrake.errors import UsageError
from tipdrake.objects import TAG_ID, TAG_SIZE
from tipdrake.station import (
    CameraPoseOf,
    GetTippingSetup,
    LoadScenario,
    MakeStation,
    ResolveScenario,
    Scenario,
)
from tipdrake.systems.parallel_camera import CloseProcessCameras, ProcessCamera
from tipdrake.systems.tag_tilt import TagTilt
from tipdrake.vision.intrinsics import CameraIntrinsics

RATE = 30.0
DELAY = 0.9 / RATE
# Output instants checked: before the first output, then just after outputs 0..5.
TIMES = [0.02] + [k / RATE + DELAY + 1e-3 for k in range(6)]


def _scenario(renderer: str) -> Scenario:
    scenario = ResolveScenario(Scenario())
    scenario.camera.enabled = True
    scenario.camera.renderer = renderer
    return scenario


def _moving_station(renderer: str):
    """The station with the arm commanded away from its start pose: the finger moves in
    view, so consecutive frames differ."""
    scenario = _scenario(renderer)
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    q_command = np.asarray(scenario.q0) + np.array([0.15, 0.0, 0.0, 0.0, 0.0, 0.0])
    station.GetInputPort("irb120.position").FixValue(context, q_command)
    station.GetInputPort("ft_sensor.tare").FixValue(context, [0.0])
    return station, simulator


def _frames(station, simulator) -> list[tuple[float, np.ndarray | None]]:
    frames = []
    context = simulator.get_context()
    for t in TIMES:
        simulator.AdvanceTo(t)
        image = station.GetOutputPort("camera0.rgb_image").Eval(context)
        image_time = float(station.GetOutputPort("camera0.image_time").Eval(context)[0])
        pixels = np.array(image.data, copy=True) if image.width() > 0 else None
        frames.append((image_time, pixels))
    return frames


def test_process_camera_renders_the_inline_cameras_images_on_the_same_schedule():
    inline = _frames(*_moving_station("inline"))
    station, simulator = _moving_station("process")
    process = _frames(station, simulator)
    camera = station.GetSubsystemByName("camera0")
    assert camera.stats.frames >= 6
    assert CloseProcessCameras(station) == 1

    for frames in (inline, process):
        image_time, pixels = frames[0]
        assert math.isnan(image_time) and pixels is None  # nothing before the first output
        for k, (image_time, pixels) in enumerate(frames[1:]):
            assert image_time == pytest.approx(k / RATE, abs=1e-12)  # the capture time
            assert pixels.shape == (480, 640, 4)
    for (_, a), (_, b) in zip(inline[1:], process[1:], strict=True):
        np.testing.assert_array_equal(a, b)  # pixel-identical
    # The finger moves in view: the frames are of different states, not one image repeated.
    changed = [np.any(a != b) for (_, a), (_, b) in zip(process[1:], process[2:], strict=False)]
    assert sum(changed) >= 3


def test_tag_tilt_stamps_frames_with_their_capture_time():
    """Wired as the trial should be (image_time connected, ticking 1 ms after each output),
    tilt_age is the age of the frame's capture, latency included."""
    scenario = _scenario("process")
    station = MakeStation(scenario)
    builder = DiagramBuilder()
    builder.AddSystem(station)
    cam = scenario.camera
    intrinsics = CameraIntrinsics.from_fov_y(cam.width, cam.height, cam.fov_y)
    tilt = builder.AddSystem(
        TagTilt(
            intrinsics,
            TAG_SIZE,
            tag_id=TAG_ID,
            axis_W=GetTippingSetup(scenario).pivot_axis_W,
            X_WC=CameraPoseOf(scenario),
            rate_hz=cam.rate_hz,
            frame_offset_s=cam.output_delay_s() + 1e-3,
            image_time_input=True,
        )
    )
    for port in ("camera0.rgb_image", "camera0.image_time"):
        builder.Connect(station.GetOutputPort(port), tilt.GetInputPort(port))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station_context = station.GetMyMutableContextFromRoot(context)
    station.GetInputPort("irb120.position").FixValue(station_context, scenario.q0)
    station.GetInputPort("ft_sensor.tare").FixValue(station_context, [0.0])
    tilt_context = tilt.GetMyContextFromRoot(context)
    try:
        t = 0.5
        simulator.AdvanceTo(t)
        last_capture = math.floor((t - DELAY) * RATE) / RATE  # 14 / 30: output at 0.4967
        assert tilt.GetOutputPort("tag_visible").Eval(tilt_context)[0] == 1.0
        age = tilt.GetOutputPort("tilt_age").Eval(tilt_context)[0]
        assert age == pytest.approx(t - last_capture, abs=1e-9)
        assert abs(tilt.GetOutputPort("theta").Eval(tilt_context)[0]) < math.radians(0.3)
    finally:
        CloseProcessCameras(diagram)


class _TurningArm(LeafSystem):
    """The station's default plant state with the arm's first joint turning at 1 rad/s:
    every frame is a new state (the worker's cache would answer a repeated one itself)."""

    def __init__(self, x0: np.ndarray):
        super().__init__()
        self._x0 = np.array(x0)
        self.DeclareVectorOutputPort("x", len(x0), self._calc)

    def _calc(self, context, output):
        x = self._x0.copy()
        x[0] += context.get_time()
        output.SetFromVector(x)


def _camera_on_a_turning_arm(frame_timeout_s: float):
    """A ProcessCamera alone, with its own frame timeout."""
    scenario = _scenario("process")
    plant = MakeStation(ResolveScenario(Scenario())).GetSubsystemByName("plant")
    x0 = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    builder = DiagramBuilder()
    source = builder.AddSystem(_TurningArm(x0))
    camera = builder.AddSystem(
        ProcessCamera(
            yaml_dump_typed(scenario),
            scenario.camera.width,
            scenario.camera.height,
            plant.num_positions(),
            plant.num_velocities(),
            rate_hz=RATE,
            output_delay=DELAY,
            frame_timeout_s=frame_timeout_s,
        )
    )
    builder.Connect(source.get_output_port(), camera.GetInputPort("plant_state"))
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.05)  # worker started, first frame rendered
    return camera, simulator


def test_a_killed_worker_is_a_clear_error_not_a_hang():
    camera, simulator = _camera_on_a_turning_arm(frame_timeout_s=30.0)
    camera.process.kill()
    camera.process.wait(timeout=10)
    with pytest.raises(RuntimeError, match=r"camera0: the render worker \(pid \d+\) died"):
        simulator.AdvanceTo(0.2)
    camera.close()


def test_a_stalled_worker_times_out_with_a_clear_error():
    camera, simulator = _camera_on_a_turning_arm(frame_timeout_s=1.0)
    os.kill(camera.process.pid, signal.SIGSTOP)
    try:
        with pytest.raises(RuntimeError, match=r"gave no frame within 1 s"):
            simulator.AdvanceTo(0.2)
    finally:
        os.kill(camera.process.pid, signal.SIGCONT)
        camera.close()
    assert camera.process.poll() is not None


def test_worker_ends_with_close_and_at_interpreter_exit():
    station = MakeStation(_scenario("process"))
    worker = station.GetSubsystemByName("camera0").process
    assert worker.poll() is None
    assert CloseProcessCameras(station) == 1
    assert worker.poll() is not None

    # A script that builds a station (no __main__ guard) and exits without closing it.
    script = textwrap.dedent(
        """
        from tipdrake.station import MakeStation, ResolveScenario, Scenario
        scenario = ResolveScenario(Scenario())
        scenario.camera.enabled = True
        camera = MakeStation(scenario).GetSubsystemByName("camera0")
        camera._worker.wait_ready(120.0)
        print(camera.process.pid, flush=True)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=180
    )
    assert done.returncode == 0, done.stderr
    assert "leaked shared_memory" not in done.stderr
    pid = int(done.stdout.split()[-1])
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_camera_timing_options_load_and_are_checked():
    scenario = LoadScenario(data="camera: {renderer: inline, output_delay: 0.0, rate_hz: 25.0}")
    assert scenario.camera.renderer == "inline"
    assert scenario.camera.output_delay_s() == 0.0
    assert Scenario().camera.output_delay_s() == pytest.approx(0.9 / 30.0)
    for camera_yaml, message in [
        ("{renderer: gpu}", "camera.renderer must be one of process, inline"),
        ("{output_delay: 0.04}", r"camera.output_delay must be in \(0, 1/rate_hz"),
        ("{renderer: process, output_delay: 0.0}", r"must be in \(0, "),
    ]:
        bad = LoadScenario(data=f"camera: {camera_yaml}")
        bad.camera.enabled = True
        with pytest.raises(UsageError, match=message):
            MakeStation(bad)
