"""Real-time factor of the closed-loop trial with the camera rendering at 30 fps (issue 5).

Runs one box trial (controller mpc) with the truth tilt and the same trial with the vision
tilt (VTK render -> TagTilt), and prints each one's simulated time, wall time, CPU time and
real-time factor. Then it splits the vision trial's extra cost per camera frame:

- rendering: RgbdSensorDiscrete's zero-order holds sample ALL its images every tick, used or
  not, so each frame renders the colour image AND two depth images (32-bit and 16-bit);
  each is timed on its own by evaluating the sensor's ports at a changed state;
- TagTilt: its whole per-frame update (detection, pose, tracker), timed inside the trial.

CPU time is the figure to compare across runs on a shared machine; wall time is what a user
waits. Usage: python benchmarks/bench_vision_loop.py [--eta 0.5] [--object box]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from tipdrake.experiments import TrialConfig, run_trial
from tipdrake.objects import models_dir
from tipdrake.station import LoadScenario, MakeStation
from tipdrake.systems.tag_tilt import TagTilt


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


def _run(scenario_path: str, eta: float, tilt: str) -> dict:
    config = TrialConfig(scenario=LoadScenario(scenario_path), eta=eta, tilt=tilt, seed=0)
    cpu = time.process_time()
    result, _, _ = run_trial(config)
    cpu = time.process_time() - cpu
    sim, wall = result.sim_s, result.wall_s
    print(
        f"  {tilt:6s}  {result.status:7s}  sim {sim:5.1f} s  wall {wall:6.1f} s  cpu {cpu:6.1f} s"
        f"  real-time factor {sim / wall:4.2f} (wall)  {sim / cpu:4.2f} (cpu)"
    )
    fit = result.offline.combined if result.offline.ok else None
    return {"sim": sim, "wall": wall, "cpu": cpu, "fit": fit}


def _render_costs(scenario_path: str, repeats: int = 20) -> dict[str, tuple[float, float]]:
    """Mean (wall, cpu) s of rendering each image camera0 produces, at the trial's scene."""
    scenario = LoadScenario(scenario_path)
    scenario.camera.enabled = True
    station = MakeStation(scenario)
    context = station.CreateDefaultContext()
    sensor = station.GetSubsystemByName("camera0").sensor()
    sensor_context = sensor.GetMyContextFromRoot(context)
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    ports = {
        "colour": sensor.color_image_output_port(),
        "depth 32F": sensor.depth_image_32F_output_port(),
        "depth 16U": sensor.depth_image_16U_output_port(),
    }
    costs = {}
    for name, port in ports.items():
        walls, cpus = [], []
        for i in range(repeats + 3):  # the first renders warm up VTK
            q = plant.GetPositions(plant_context)
            q[0] += 1e-6  # a new state: the cached image is invalid
            plant.SetPositions(plant_context, q)
            wall, cpu = time.perf_counter(), time.process_time()
            port.Eval(sensor_context)
            if i >= 3:
                walls.append(time.perf_counter() - wall)
                cpus.append(time.process_time() - cpu)
        costs[name] = (float(np.mean(walls)), float(np.mean(cpus)))
    return costs


def _station_alone(scenario_path: str, camera: bool, duration: float = 3.0) -> dict:
    """The station by itself, arm holding its start pose: the physics (+ camera) floor."""
    scenario = LoadScenario(scenario_path)
    scenario.camera.enabled = camera
    station = MakeStation(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.GetInputPort("irb120.position").FixValue(context, np.asarray(scenario.q0))
    station.GetInputPort("ft_sensor.tare").FixValue(context, [0.0])
    simulator.AdvanceTo(0.1)
    wall, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(0.1 + duration)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    label = "with camera" if camera else "no camera  "
    print(
        f"  station alone, {label}: real-time factor {duration / wall:4.2f} (wall) "
        f"{duration / cpu:4.2f} (cpu)"
    )
    return {"sim": duration, "wall": wall, "cpu": cpu}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eta", type=float, default=0.5)
    parser.add_argument("--object", default="box", help="a scenario in models/scenarios")
    args = parser.parse_args()
    path = str(models_dir() / "scenarios" / f"{args.object}.yaml")
    rate = LoadScenario(path).camera.rate_hz

    print(f"closed-loop trial, {args.object}, controller mpc, eta {args.eta}, camera {rate:g} fps")
    truth = _run(path, args.eta, "truth")
    clock = _Clock()
    original = TagTilt._on_frame
    TagTilt._on_frame = clock.timed(original)  # bound at construction: patch before the run
    try:
        vision = _run(path, args.eta, "vision")
    finally:
        TagTilt._on_frame = original
    frames = clock.calls
    if truth["fit"] is not None and vision["fit"] is not None:
        ratios = {
            name: getattr(vision["fit"], name) / getattr(truth["fit"], name) - 1.0
            for name in ("mass", "z_c", "theta_star")
        }
        print(
            "  vision vs truth estimate: "
            + ", ".join(f"{k} {100 * v:+.2f} %" for k, v in ratios.items())
        )

    print(f"\nper camera frame ({frames} frames in the vision trial; wall / cpu ms)")
    extra_wall = (vision["wall"] - truth["wall"]) / frames
    extra_cpu = (vision["cpu"] - truth["cpu"]) / frames
    print(f"  vision trial minus truth trial  {1e3 * extra_wall:6.1f} / {1e3 * extra_cpu:6.1f}")
    renders = _render_costs(path)
    for name, (wall, cpu) in renders.items():
        print(f"  render {name:9s}                {1e3 * wall:6.1f} / {1e3 * cpu:6.1f}")
    print(
        f"  TagTilt update (detect + track)  {1e3 * clock.wall / frames:6.1f} / "
        f"{1e3 * clock.cpu / frames:6.1f}"
    )
    render_cpu = sum(cpu for _, cpu in renders.values())
    depth_cpu = render_cpu - renders["colour"][1]
    print(
        f"\nrendering alone costs {render_cpu * rate:.2f} cpu s per simulated s "
        f"(depth, unused: {depth_cpu * rate:.2f}), so it caps the real-time factor at "
        f"{1 / (render_cpu * rate):.2f} even with everything else free "
        f"({1 / (renders['colour'][1] * rate):.2f} with colour only)."
    )
    print()
    _station_alone(path, camera=False)
    _station_alone(path, camera=True)


if __name__ == "__main__":
    main()
