"""Randomized safety check in Drake: does any trial topple its object?

    python benchmarks/bench_safety_random.py [--n 20] [--seed 0] [--jobs 2]

Each trial draws a catalogue object, table and finger friction, a push height of 0.75-1.0
of the object's recommended one, eta from 0.02 to 0.7 and a controller, and runs with the
truth tilt source and the sensor noise model. It goes straight to run_trial, so only the
online eta floor and the theta* watchdog stand between a small eta and a topple (the path
a real rig takes: `simulate` would also raise eta before motion). Objects that would slide
before tipping are refused before motion, as `simulate` does. Prints one line per trial
and the tally: toppled, accepted (with the worst error), refused by reason.
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

OBJECTS = ("box", "heart", "flashlight", "monitor")


def draw(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "object": OBJECTS[int(rng.integers(len(OBJECTS)))],
        "table_friction": round(float(rng.uniform(0.4, 0.8)), 3),
        "fingertip_friction": round(float(rng.uniform(0.2, 0.6)), 3),
        "height_fraction": round(float(rng.uniform(0.75, 1.0)), 3),
        "eta": round(float(np.exp(rng.uniform(np.log(0.02), np.log(0.7)))), 3),
        "controller": ("mpc", "constant")[int(rng.integers(2))],
        "seed": seed,
    }


def run_one(spec: dict) -> dict:
    from tipdrake.closed_loop import TrialConfig, check_feasibility
    from tipdrake.experiments import run_trial
    from tipdrake.objects import models_dir
    from tipdrake.station import GetTippingSetup, LoadScenario, ResolveScenario

    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / f"{spec['object']}.yaml"))
    scenario.table_friction = spec["table_friction"]
    scenario.fingertip_friction = spec["fingertip_friction"]
    recommended = GetTippingSetup(ResolveScenario(scenario)).push_height
    scenario.push_height = round(spec["height_fraction"] * recommended, 4)
    config = TrialConfig(
        scenario=scenario,
        eta=spec["eta"],
        controller=spec["controller"],
        tilt="truth",
        seed=spec["seed"],
    )
    out = dict(spec, push_height=scenario.push_height)
    verdict = check_feasibility(config)
    if not verdict.feasible:
        return dict(out, status="refused", reason=f"before motion: {verdict.reason}")
    start = time.perf_counter()
    result, td, simulator = run_trial(config)
    est = td.estimator.estimator(td.estimator.GetMyContextFromRoot(simulator.get_context()))
    rel = result.offline.rel_error() if result.offline.ok else None
    return dict(
        out,
        status=result.status,
        reason=result.reason,
        toppled=result.toppled,
        margin_deg=math.degrees(result.theta_star_true - result.max_theta_true),
        eta_applied=est.eta_applied,
        error=max(abs(rel["mass"]), abs(rel["z_c"])) if rel else math.nan,
        wall_s=time.perf_counter() - start,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    specs = [draw(args.seed + i) for i in range(args.n)]
    rows = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(run_one, specs):
            rows.append(row)
            print(
                f"seed {row['seed']:4d} {row['object']:<10} {row['controller']:<8} "
                f"eta {row['eta']:.3f} -> {row.get('eta_applied', math.nan):.3f}  "
                f"mu {row['table_friction']:.2f}/{row['fingertip_friction']:.2f}  "
                f"h {row['push_height']:.3f}  {row['status']:<7} "
                f"margin {row.get('margin_deg', math.nan):5.2f} deg  "
                f"err {100 * row.get('error', math.nan):5.2f} %  {row['reason'][:70]}",
                flush=True,
            )
    toppled = [r for r in rows if r.get("toppled")]
    ok = [r for r in rows if r["status"] == "ok"]
    refused = [r for r in rows if r["status"] != "ok"]
    margins = [r["margin_deg"] for r in rows if "margin_deg" in r]
    print(
        f"{len(rows)} trials: {len(toppled)} toppled, {len(ok)} accepted (worst error "
        f"{100 * max([r['error'] for r in ok], default=math.nan):.2f} %), {len(refused)} "
        f"refused; smallest margin to theta* {min(margins, default=math.nan):.2f} deg"
    )
    for r in refused:
        print(f"  refused seed {r['seed']}: {r['reason']}")


if __name__ == "__main__":
    main()
