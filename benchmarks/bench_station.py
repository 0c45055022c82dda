"""Real-time factor of the simulated station: the box pushed by the whole IRB120.

The same open-loop push the tests use (tipdrake.station.PlanScriptedPush), at the paper's
5 mm/s, up to 0.8 theta*, SAP and lagged, 1 ms steps. Prints simulated seconds per wall
second and per CPU second (the CPU figure is what one core delivers when the machine is
shared). Target: >= 2x real time on one core. Also measured with the fingertip's contact
mesh at 12 mm (`fingertip_mesh_resolution: 0.012`, Drake's coarsest sphere), the fast and
less faithful setting, against the tool model's converged 4 mm.

    /work/venv/bin/python benchmarks/bench_station.py [--speed 0.005] [--approximation sap]
"""

from __future__ import annotations

import argparse
import time

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource

from tipdrake.objects import models_dir
from tipdrake.station import GetTippingSetup, LoadScenario, MakeStation, PlanScriptedPush


def measure(approximation: str, speed: float, mesh: float | None) -> tuple[float, float, float]:
    """(simulated s, wall s, CPU s) of one box push."""
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / "box.yaml"))
    scenario.plant.discrete_contact_approximation = approximation
    scenario.fingertip_mesh_resolution = mesh
    setup = GetTippingSetup(scenario)
    push = PlanScriptedPush(scenario, speed, 0.8 * setup.theta_star)
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario))
    source = builder.AddSystem(TrajectorySource(push.q_traj))
    builder.Connect(source.get_output_port(), station.GetInputPort("irb120.position"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    wall, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(push.t_end)
    return push.t_end, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=0.005, help="push speed, m/s")
    parser.add_argument("--approximation", choices=["sap", "lagged"], action="append")
    args = parser.parse_args()
    for mesh, label in ((None, "4 mm mesh (default)"), (0.012, "12 mm mesh")):
        for approximation in args.approximation or ["sap", "lagged"]:
            sim_s, wall_s, cpu_s = measure(approximation, args.speed, mesh)
            print(
                f"box push {args.speed * 1e3:.0f} mm/s, {approximation:6s}, {label}: "
                f"{sim_s:.1f} s simulated, real-time factor {sim_s / wall_s:.2f}x wall, "
                f"{sim_s / cpu_s:.2f}x CPU"
            )


if __name__ == "__main__":
    main()
