"""Real-time factor of the closed-loop trial with the camera rendering at 30 fps (issue 5).

Runs one box trial (controller mpc) with the truth tilt, then the same trial with the vision
tilt (camera0 -> TagTilt) rendered inline (on the simulation's thread) and in a worker
process (tipdrake.systems.parallel_camera, on the other core), and the station alone (arm
holding its pose) without a camera and with each renderer. For each it prints simulated
time, wall time and CPU time, and the real-time factors (simulated s per wall s, per CPU s).

CPU time counts the worker process too (it is a child: its time is read after it ends), and
"sim cpu" is the simulation's own process alone: with the process renderer, rendering is
moved off it, so "sim cpu" bounds the real-time factor when the two cores are free. On a
shared machine the wall figures move with the load; compare CPU figures across runs.

Per camera frame it prints the colour render's cost inline, the worker's render cost, how
long the simulation was blocked waiting for the worker, and TagTilt's update, and the same
renderer's cost for an empty scene at the same resolution (what a frame costs before there
is anything to draw: clearing and reading back the pixels).

Last, the CPU budget: CPU seconds that one simulated second needs (the loop without a camera,
the plant alone, rendering at rate_hz) against what the machine's cores give at 2x real time.

Usage: python benchmarks/bench_vision_loop.py [--eta 0.5] [--object box]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator

from tipdrake.closed_loop import TrialConfig
from tipdrake.experiments import run_trial
from tipdrake.objects import models_dir
from tipdrake.station import LoadScenario, MakeStation
from tipdrake.systems.camera_worker import InlineCameraScene
from tipdrake.systems.parallel_camera import CloseProcessCameras, WorkerStats
from tipdrake.systems.tag_tilt import TagTilt


@dataclass
class _Run:
    sim: float
    wall: float
    cpu: float  # this process
    worker_cpu: float  # finished child processes (the render worker)
    stats: WorkerStats | None = None
    fit: object = None

    def line(self, label: str) -> str:
        total = self.cpu + self.worker_cpu
        return (
            f"  {label:26s} sim {self.sim:5.1f} s  wall {self.wall:6.1f} s  cpu {total:6.1f} s"
            f" (sim {self.cpu:5.1f} + worker {self.worker_cpu:5.1f})   real-time factor"
            f" {self.sim / self.wall:4.2f} wall, {self.sim / total:4.2f} cpu,"
            f" {self.sim / self.cpu:4.2f} sim cpu"
        )


class _Meter:
    """Wall, own CPU and finished-children CPU over a block (os.times counts a child's
    time once it has been waited for, which closing a ProcessCamera does)."""

    def __enter__(self):
        self._wall, self._times = time.perf_counter(), os.times()
        return self

    def __exit__(self, *exc):
        end = os.times()
        self.wall = time.perf_counter() - self._wall
        self.cpu = end.user + end.system - self._times.user - self._times.system
        self.children = max(
            0.0,
            (
                end.children_user
                + end.children_system
                - self._times.children_user
                - self._times.children_system
            ),
        )


class _Clock:
    """Wall and CPU seconds accumulated over calls."""

    def __init__(self):
        self.wall = self.cpu = 0.0
        self.calls = 0

    def timed(self, function):
        def wrapper(*args):
            wall, cpu = time.perf_counter(), time.process_time()
            try:
                return function(*args)
            finally:
                self.wall += time.perf_counter() - wall
                self.cpu += time.process_time() - cpu
                self.calls += 1

        return wrapper


def _trial(scenario_path: str, eta: float, tilt: str, renderer: str) -> _Run:
    scenario = LoadScenario(scenario_path)
    scenario.camera.renderer = renderer
    config = TrialConfig(scenario=scenario, eta=eta, tilt=tilt, seed=0)
    with _Meter() as meter:
        result, trial_diagram, _ = run_trial(config)
        stats = None
        if tilt == "vision" and renderer == "process":
            stats = trial_diagram.station.GetSubsystemByName("camera0").stats
        CloseProcessCameras(trial_diagram.diagram)
    if result.status != "ok":
        print(f"  ({tilt} {renderer}: {result.status}, {result.reason})")
    fit = result.offline.combined if result.offline.ok else None
    return _Run(result.sim_s, meter.wall, meter.cpu, meter.children, stats, fit)


def _station_alone(scenario_path: str, renderer: str | None, duration: float = 3.0) -> _Run:
    """The station by itself, arm holding its start pose: the physics (+ camera) floor.
    The object settles within the first frames, so the arm is nudged every step to keep
    each frame a new state (a repeated state is never re-rendered by the worker)."""
    scenario = LoadScenario(scenario_path)
    scenario.camera.enabled = renderer is not None
    scenario.camera.renderer = renderer or "inline"
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    q0 = np.asarray(scenario.q0)
    command = station.GetInputPort("irb120.position")
    command.FixValue(context, q0)
    station.GetInputPort("ft_sensor.tare").FixValue(context, [0.0])
    simulator.AdvanceTo(0.1)  # start-up (worker, first render) is not what is measured
    stats = None
    with _Meter() as meter:
        for t in np.arange(0.1, 0.1 + duration, 0.01) + 0.01:
            command.FixValue(context, q0 + [0.02 * np.sin(t), 0, 0, 0, 0, 0])
            simulator.AdvanceTo(t)
        if renderer == "process":
            stats = station.GetSubsystemByName("camera0").stats
        CloseProcessCameras(station)
    return _Run(duration, meter.wall, meter.cpu, meter.children, stats)


def _inline_render_cost(scenario_path: str, repeats: int = 20) -> tuple[float, float]:
    """Mean (wall, cpu) s of one inline colour render of camera0 at a changed state."""
    scene = InlineCameraScene.build(LoadScenario(scenario_path))
    walls, cpus = [], []
    for i in range(repeats + 3):  # the first renders warm up VTK
        q = scene.plant.GetPositions(scene.plant_context)
        q[0] += 1e-6  # a new state: the cached image is invalid
        scene.plant.SetPositions(scene.plant_context, q)
        wall, cpu = time.perf_counter(), time.process_time()
        scene.render()
        if i >= 3:
            walls.append(time.perf_counter() - wall)
            cpus.append(time.process_time() - cpu)
    return float(np.mean(walls)), float(np.mean(cpus))


def _empty_render_cost(width: int, height: int, fov_y: float, repeats: int = 20) -> float:
    """Mean cpu s of one colour render by the station's renderer (RenderEngineVtk, default
    parameters) of a scene with no geometry: the renderer's cost per frame before drawing."""
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
        SceneGraph,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo

    scene_graph = SceneGraph()
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    context = scene_graph.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(context)
    core = RenderCameraCore(
        "vtk", CameraInfo(width, height, fov_y), ClippingRange(0.05, 5.0), RigidTransform()
    )
    camera = ColorRenderCamera(core, False)
    cpus = []
    for i in range(repeats + 3):  # the first renders warm up VTK
        cpu = time.process_time()
        query.RenderColorImage(camera, scene_graph.world_frame_id(), RigidTransform([0, 0, i]))
        if i >= 3:
            cpus.append(time.process_time() - cpu)
    return float(np.mean(cpus))


def _worker_line(label: str, stats: WorkerStats) -> str:
    frames = max(stats.frames, 1)
    return (
        f"  {label:26s} {stats.frames} frames: render {1e3 * stats.render_cpu_s / frames:5.1f}"
        f" cpu ms/frame in the worker; simulation blocked {1e3 * stats.blocked_wall_s:6.0f}"
        f" ms in all ({1e3 * stats.blocked_wall_s / frames:4.1f} ms/frame);"
        f" worker start-up {stats.startup_wall_s:4.2f} s"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eta", type=float, default=0.5)
    parser.add_argument("--object", default="box", help="a scenario in models/scenarios")
    args = parser.parse_args()
    path = str(models_dir() / "scenarios" / f"{args.object}.yaml")
    camera = LoadScenario(path).camera
    print(
        f"closed-loop trial, {args.object}, controller mpc, eta {args.eta}, camera "
        f"{camera.rate_hz:g} fps {camera.width}x{camera.height}, output delay "
        f"{1e3 * camera.output_delay_s():.1f} ms"
    )
    truth = _trial(path, args.eta, "truth", "inline")
    print(truth.line("truth tilt"))
    clock = _Clock()
    original = TagTilt._on_frame
    TagTilt._on_frame = clock.timed(original)  # bound at construction: patch before the run
    try:
        runs = {r: _trial(path, args.eta, "vision", r) for r in ("inline", "process")}
    finally:
        TagTilt._on_frame = original
    for renderer, run in runs.items():
        print(run.line(f"vision tilt, {renderer}"))
    for renderer, run in runs.items():
        if truth.fit is not None and run.fit is not None:
            ratios = ", ".join(
                f"{name} {100 * (getattr(run.fit, name) / getattr(truth.fit, name) - 1):+.2f} %"
                for name in ("mass", "z_c", "theta_star")
            )
            print(f"  vision ({renderer}) vs truth estimate: {ratios}")

    print("\nstation alone, arm holding (nudged), 3 s")
    plant_alone = _station_alone(path, None)
    print(plant_alone.line("no camera"))
    alone = {r: _station_alone(path, r) for r in ("inline", "process")}
    for renderer, run in alone.items():
        print(run.line(f"camera {renderer}"))

    print("\nper camera frame")
    wall, cpu = _inline_render_cost(path)
    print(f"  inline colour render       {1e3 * wall:5.1f} wall / {1e3 * cpu:5.1f} cpu ms")
    print(_worker_line("worker, vision trial", runs["process"].stats))
    print(_worker_line("worker, station alone", alone["process"].stats))
    frames = max(clock.calls, 1)
    print(
        f"  TagTilt update             {1e3 * clock.wall / frames:5.1f} wall / "
        f"{1e3 * clock.cpu / frames:5.1f} cpu ms ({clock.calls} updates, both vision trials)"
    )
    empty = _empty_render_cost(camera.width, camera.height, camera.fov_y)
    print(f"  empty scene, same renderer {1e3 * empty:5.1f} cpu ms")

    cores = len(os.sched_getaffinity(0))
    loop, plant = truth.cpu / truth.sim, plant_alone.cpu / plant_alone.sim
    render, floor = cpu * camera.rate_hz, empty * camera.rate_hz
    tag = clock.cpu / max(clock.calls, 1) * camera.rate_hz
    print(f"\nCPU budget, cpu s per simulated s ({cores} cores give {cores / 2:.2f} at 2x)")
    print(f"  loop without a camera      {loop:5.2f}   (the plant alone {plant:5.2f})")
    fps = f"{camera.rate_hz:g} fps"
    print(f"  rendering at {fps:10s}    {render:5.2f}   (empty scene {floor:5.2f})")
    print(f"  TagTilt at {fps:12s}    {tag:5.2f}")
    print(
        f"  vision loop needs          {loop + render + tag:5.2f}   (the plant and the render"
        f" alone {plant + render:4.2f}, leaving {cores / 2 - plant - render:+5.2f} at 2x for"
        f" the rest of the loop, which takes {loop - plant:4.2f})"
    )


if __name__ == "__main__":
    main()
