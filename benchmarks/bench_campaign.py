"""Trials per core-hour of a fixed campaign, against the code the campaigns issue started
from, side by side in one run.

    python benchmarks/bench_campaign.py [--n 20] [--seed 0] [--baseline REV] [--scaling N]
                                        [--record]

(--n 0 with --scaling N measures the scaling alone.)

The fixed campaign is the first N trials of seed S (generated objects, no faults) that pass
the current checks before motion. The baseline is the package at --baseline, taken from this
repository's history with `git archive`; each of its trials runs in a fresh interpreter with
that tree first on the path. The current code runs the same trial through
tipdrake.campaign.run_spec, its checks before motion included. Both get the same object,
frictions, controller, seed and the eta the current checks apply (the baseline had no eta
floor, and a topple is not what is timed here). Each clock starts after its imports.

Both runs of a trial go to two workers at the same time, so they see the same load. A
trial's wall time on its worker is one core's time; trials per core-hour is
3600 N / (sum of wall times). Prints each trial's pair, both throughputs, their ratio and
each side's accuracy. --scaling N then runs N trials on 1 and on 2 workers through the
campaign's own engine and prints each one's trials per wall-clock hour and the speed-up.
--record writes the ratio into docs/performance.md's headline figures and the README's copy.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from tipdrake.campaign.engine import run_local
from tipdrake.campaign.plan import draw_spec
from tipdrake.campaign.run_spec import prepare_trial, run_spec
from tipdrake.reproduce.readme import publish_headline

# main when the campaigns issue was filed
BASELINE_REV = "42ce9af"
REPO = Path(__file__).resolve().parents[1]

# Runs in the baseline's interpreter: its own API (TrialConfig, run_trial) on the trial.
BASELINE_TRIAL = """
import json, sys, time
# The baseline's tree is first on the path; an editable install of the current tree adds
# a meta-path finder that would serve any module the baseline lacks from the current tree.
# Without it, such a module fails to import instead of mixing the two codes.
sys.meta_path[:] = [f for f in sys.meta_path
                    if not getattr(f, "__module__", "").startswith("__editable__")]
from tipdrake.experiments import TrialConfig, check_feasibility, run_trial
from tipdrake.station import GetTippingSetup, LoadScenario, ResolveScenario
job = json.loads(sys.argv[1])
start = time.perf_counter()
scenario = LoadScenario()
scenario.object = job["object"]
scenario.table_friction = job["table_friction"]
scenario.fingertip_friction = job["fingertip_friction"]
setup = GetTippingSetup(ResolveScenario(scenario))
config = TrialConfig(
    scenario=scenario, eta=job["eta"], controller=job["controller"], tilt="truth",
    seed=job["seed"],
)
assert check_feasibility(config).feasible
result, _, _ = run_trial(config)
row = {"status": result.status, "toppled": result.toppled, "sim_s": result.sim_s,
       "mass_err": float("nan"), "z_c_err": float("nan")}
if result.offline.ok:
    c = result.offline.combined
    row.update(mass_err=c.mass / setup.mass - 1.0, z_c_err=c.z_c / setup.z_c - 1.0)
row["wall_s"] = time.perf_counter() - start
print(json.dumps(row))
"""


def _warm_up() -> None:
    import tipdrake.experiments  # noqa: F401 - imported before any clock starts


def _run(job: tuple) -> tuple[str, int, dict]:
    side, spec, arg = job
    if side == "current":
        return side, spec.index, run_spec(spec, Path(arg))
    env = dict(os.environ, PYTHONPATH=arg)
    out = subprocess.run(
        [sys.executable, "-c", BASELINE_TRIAL, json.dumps(spec)],
        env=env, capture_output=True, text=True, check=True, cwd=arg,
    )  # fmt: skip
    return side, spec["index"], json.loads(out.stdout.strip().splitlines()[-1])


def _baseline_tree(rev: str) -> str:
    tree = tempfile.mkdtemp(prefix="bench_campaign_baseline_")
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", rev, "tipdrake", "models"],
        capture_output=True, check=True,
    )  # fmt: skip
    subprocess.run(["tar", "-x", "-C", tree], input=archive.stdout, check=True)
    return tree


def _fixed_campaign(seed: int, n: int, objects: Path) -> list[tuple]:
    """(spec, the baseline's job) for the first n trials of `seed` that pass the checks."""
    trials, index = [], 0
    while len(trials) < n:
        spec = draw_spec(seed, index)
        index += 1
        config = prepare_trial(spec, objects, {})
        if config is None:
            continue
        job = {
            "index": spec.index,
            "object": config.scenario.object,
            "table_friction": spec.table_friction,
            "fingertip_friction": spec.fingertip_friction,
            "eta": config.eta,
            "controller": spec.controller,
            "seed": spec.seed,
        }
        trials.append((spec, job))
    return trials


def _worst(row: dict) -> float:
    return max(abs(row["mass_err"]), abs(row["z_c_err"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", default=BASELINE_REV, metavar="REV")
    parser.add_argument("--scaling", type=int, default=0, metavar="N")
    parser.add_argument("--record", action="store_true", help="write the headline figure")
    args = parser.parse_args()
    objects = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    if args.n:
        trials = _fixed_campaign(args.seed, args.n, objects)
        ratio = _side_by_side(trials, objects, args.baseline)
        if args.record:
            publish_headline(
                "campaign trials per core-hour",
                f"{ratio:.2f}x on {len(trials)} trials (seed {args.seed}), side by side",
            )
    if args.scaling:
        specs = [spec for spec, _ in _fixed_campaign(args.seed, args.scaling, objects)]
        _scaling(specs, objects)


def _side_by_side(trials: list[tuple], objects: Path, rev: str) -> float:
    """Runs the pairs, prints them and the totals; returns the throughput ratio."""
    tree = _baseline_tree(rev)
    print(f"{len(trials)} trials, current code against {rev}, two at a time", flush=True)
    work = []
    for spec, job in trials:
        work += [("current", spec, str(objects)), ("baseline", job, tree)]
    rows: dict[str, dict[int, dict]] = {"baseline": {}, "current": {}}
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=context, initializer=_warm_up) as pool:
        for side, index, row in pool.map(_run, work):
            rows[side][index] = row
            if index in rows["baseline"] and index in rows["current"]:
                a, b = rows["baseline"][index], rows["current"][index]
                print(
                    f"trial {index:3d} {b['kind']:<8} m {b['mass']:5.2f} kg {b['controller']:<8} "
                    f"{b['status']:<7} wall {a['wall_s']:6.1f} s -> {b['wall_s']:6.1f} s, "
                    f"sim {a['sim_s']:5.1f} s -> {b['sim_s']:5.1f} s, worst error "
                    f"{100 * _worst(a):5.2f} % -> {100 * _worst(b):5.2f} %",
                    flush=True,
                )
    print()
    rate = {}
    for side, label in (("baseline", rev), ("current", "current")):
        r = list(rows[side].values())
        core_s = sum(x["wall_s"] for x in r)
        rate[side] = 3600.0 * len(r) / core_s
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
            f"{label:<8} {rate[side]:6.1f} trials per core-hour ({core_s:.0f} core-s); "
            f"{len(ok)}/{len(r)} accepted, {sum(bool(x['toppled']) for x in r)} toppled; {stats}"
        )
    ratio = rate["current"] / rate["baseline"]
    print(f"throughput ratio current / {rev}: {ratio:.2f}")
    return ratio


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
