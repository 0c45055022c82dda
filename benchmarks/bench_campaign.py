"""Trials per core-hour of a fixed campaign, with the campaign's contact settings against
the station's own, side by side in one run.

    python benchmarks/bench_campaign.py [--n 20] [--seed 0] [--jobs 2] [--scaling N]

(--n 0 with --scaling N measures the scaling alone.)

The same N trials (tipdrake.campaign.plan.draw_spec, generated objects, no faults) run
twice: with the station's settings (the fingertip ball meshed at the tool model's 4 mm, as
`tipdrake simulate` runs) and with the campaign's (tipdrake.campaign.plan.FINGERTIP_MESH_M).
The two runs of a trial are submitted next to each other, so both see the same load. A
trial's wall time on its worker is one core's time; trials per core-hour is
3600 N / (sum of wall times). Prints each trial's pair, then both throughputs and their
ratio, and the accuracy of each setting's accepted estimates. --scaling N then runs the
first N trials (campaign settings) on 1 and on 2 workers through the campaign's own
engine and prints each one's trials per wall-clock hour and the speed-up.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from tipdrake.campaign.engine import run_local
from tipdrake.campaign.plan import draw_spec
from tipdrake.campaign.run_spec import run_spec

SETTINGS = ("station", "campaign")


def _run(args: tuple[str, object, str]) -> tuple[str, dict]:
    setting, spec, objects = args
    return setting, run_spec(spec, Path(objects))


def _worst(row: dict) -> float:
    return max(abs(row["mass_err"]), abs(row["z_c_err"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--scaling", type=int, default=0, metavar="N")
    args = parser.parse_args()
    objects = tempfile.mkdtemp(prefix="bench_campaign_")
    specs = [draw_spec(args.seed, i) for i in range(max(args.n, args.scaling))]
    if args.n:
        _side_by_side(specs[: args.n], objects, args.jobs)
    if args.scaling:
        _scaling(specs[: args.scaling], Path(objects))


def _side_by_side(specs, objects: str, jobs: int) -> None:
    work = []
    for spec in specs:
        work.append(("station", dataclasses.replace(spec, fingertip_mesh_m=None), objects))
        work.append(("campaign", spec, objects))
    rows: dict[str, dict[int, dict]] = {s: {} for s in SETTINGS}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        for setting, row in pool.map(_run, work):
            rows[setting][row["index"]] = row
            if setting == "campaign":
                a, b = rows["station"][row["index"]], row
                print(
                    f"trial {b['index']:3d} {b['kind']:<8} m {b['mass']:5.2f} kg "
                    f"{b['status']:<7} wall {a['wall_s']:6.1f} s -> {b['wall_s']:6.1f} s  "
                    f"worst error {100 * _worst(a):5.2f} % -> {100 * _worst(b):5.2f} %  "
                    f"{b['reason'][:60]}",
                    flush=True,
                )
    print()
    rate = {}
    for setting in SETTINGS:
        r = list(rows[setting].values())
        core_s = sum(x["wall_s"] for x in r)
        rate[setting] = 3600.0 * len(r) / core_s
        ok = [x for x in r if x["status"] == "ok" and math.isfinite(x["mass_err"])]
        err = np.array([[abs(x["mass_err"]), abs(x["z_c_err"])] for x in ok]).reshape(-1, 2)
        stats = (
            f"|error| median m {100 * np.median(err[:, 0]):.2f} % z_c "
            f"{100 * np.median(err[:, 1]):.2f} %, max m {100 * err[:, 0].max():.2f} % z_c "
            f"{100 * err[:, 1].max():.2f} %"
            if len(ok)
            else "no accepted trial"
        )
        print(
            f"{setting:<9} {rate[setting]:6.1f} trials per core-hour ({core_s:.0f} core-s); "
            f"{len(ok)}/{len(r)} accepted, {sum(x['toppled'] for x in r)} toppled; {stats}"
        )
    print(f"throughput ratio campaign / station: {rate['campaign'] / rate['station']:.2f}")


def _scaling(specs, objects: Path) -> None:
    per_hour = {}
    for jobs in (1, 2):
        start = time.perf_counter()
        run_local(specs, objects, jobs, lambda row: None)
        per_hour[jobs] = 3600.0 * len(specs) / (time.perf_counter() - start)
        print(f"{len(specs)} trials on {jobs} worker(s): {per_hour[jobs]:.1f} trials per hour")
    print(f"speed-up from 1 to 2 workers: {per_hour[2] / per_hour[1]:.2f}")


if __name__ == "__main__":
    main()
