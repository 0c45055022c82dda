"""MPC push-speed scheduler: solve time and time-to-F_safe against the paper's 5 mm/s.

Each catalogued object (objects.md truth, paper push height) is pushed in the 1-D
quasistatic model (tipdrake.control.push_1d) from first contact to the retract trigger plus
the latency, once with SpeedScheduler (model valid from 1 deg of tilt) and once at a constant
5 mm/s. The pushed face is taken 2 d behind the pivot (symmetric footprint) with a 5 mm ball,
an approximation for the heart, flashlight and monitor. Prints per object and eta: the time
ratio MPC / constant (target <= 0.5), the overshoot past the trigger tilt (target < 0.5 deg),
the speed when the trigger fired, then the median and p99 solve time over every QP call
(target p99 < 2 ms), the share of calls that needed the fallback, and the solve time over
seeded random states near F_safe (wall and thread CPU time: the machine is shared).

    /work/venv/bin/python benchmarks/bench_mpc.py [--eta 0.1 --eta 0.5] [--z-c-error 0.03]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from tipdrake.control.mpc_speed import SpeedLimits, SpeedScheduler
from tipdrake.control.push_1d import (
    QuasistaticTipper,
    constant_policy,
    mpc_policy,
    simulate_push,
)
from tipdrake.objects import OBJECTS

BALL_RADIUS = 0.005  # m


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eta", type=float, action="append", help="F_safe / F_max")
    parser.add_argument(
        "--z-c-error", type=float, default=0.0, help="bias of the model's z_c, fraction"
    )
    parser.add_argument("--samples", type=int, default=2000, help="random-state solves")
    args = parser.parse_args()
    limits = SpeedLimits()
    solve_ms, statuses = [], []
    print(
        f"{'object':10s} {'eta':>5s} {'const s':>8s} {'mpc s':>7s} {'ratio':>6s} "
        f"{'overshoot deg':>13s} {'v_trig mm/s':>11s}"
    )
    for info in OBJECTS.values():
        tipper = QuasistaticTipper(
            info.mass, info.z_c, info.d, info.push_height, 2.0 * info.d + BALL_RADIUS
        )
        model = tipper.force_model(z_c_error=args.z_c_error)
        for eta in args.eta or [0.1, 0.5, 0.65]:
            f_safe = eta * tipper.force(0.0)
            scheduler = SpeedScheduler(limits)
            policy = mpc_policy(scheduler, tipper, f_safe, model)
            mpc = simulate_push(tipper, f_safe, policy, scheduler.dt, limits.latency_s)
            constant = simulate_push(
                tipper, f_safe, constant_policy(0.005), scheduler.dt, limits.latency_s
            )
            solve_ms.extend(
                ms for ms, s in zip(mpc.solve_ms, mpc.status, strict=True) if s != "no-model"
            )
            statuses.extend(mpc.status)
            print(
                f"{info.name:10s} {eta:5.2f} {constant.t_trigger:8.2f} {mpc.t_trigger:7.2f} "
                f"{mpc.t_trigger / constant.t_trigger:6.3f} "
                f"{math.degrees(mpc.overshoot):13.3f} {mpc.v_trigger * 1e3:11.2f}"
            )
    report_times("QP calls in the pushes above", np.array(solve_ms))
    print(f"fallback in {statuses.count('fallback') / len(statuses):.1%} of the calls")
    wall_ms, cpu_ms = random_state_times(limits, args.samples)
    report_times("random states near F_safe (box), wall", wall_ms)
    report_times("random states near F_safe (box), thread CPU", cpu_ms)


def random_state_times(limits: SpeedLimits, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(wall, thread CPU) ms of solves from seeded random tilts within 5 deg of the trigger
    and random speeds, one scheduler (warm-started from whatever it solved last, the
    hardest case). CPU time separates the solver's cost from other load on the machine."""
    info = OBJECTS["box"]
    tipper = QuasistaticTipper(
        info.mass, info.z_c, info.d, info.push_height, 2.0 * info.d + BALL_RADIUS
    )
    model, f_safe = tipper.force_model(), 0.1 * tipper.force(0.0)
    theta_s = model.tilt_at_force(f_safe)
    rng = np.random.default_rng(0)
    scheduler = SpeedScheduler(limits)
    dtheta_dx = tipper.dtheta_dx(0.0)
    wall, cpu = [], []
    for _ in range(samples):
        theta = theta_s - rng.uniform(0.0, math.radians(5.0))
        v_prev = rng.uniform(limits.v_min, limits.v_max)
        start = time.thread_time()
        wall.append(scheduler.solve(theta, v_prev, dtheta_dx, model, f_safe).solve_ms)
        cpu.append((time.thread_time() - start) * 1e3)
    return np.array(wall), np.array(cpu)


def report_times(what: str, ms: np.ndarray) -> None:
    print(
        f"solve time, {what} ({ms.size}): median {np.median(ms):.3f} ms, "
        f"p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms (target p99 < 2 ms)"
    )


if __name__ == "__main__":
    main()
