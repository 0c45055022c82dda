"""Closed loop, every object x eta: MPC vs the paper's constant 5 mm/s on the same run.

Runs the 12 (object, eta) pairs of the paper with both controllers (--seeds seeds, default
1: 24 closed-loop simulations, as `tipdrake simulate` runs them) on --jobs processes through
the reproduction's sweep runner, then prints per run: status, the combined estimate's
relative errors, fit time, cycle time, wall time and real-time factor (the machine may be
shared: wall times are what was measured, not a property of the code); per pair: the MPC /
constant cycle ratio and the accuracy of each controller, the larger of |m| and |z_c| error
(mean over the seeds); and how many pairs the MPC matches or beats. With --noiseless the
sensors are ideal (tipdrake.experiments.ideal_sensors): the systematic error alone, which a
few noisy seeds cannot resolve. With --out the runs' results.csv, logs and report.md are kept.

    /work/venv/bin/python benchmarks/bench_closed_loop.py [--jobs 2] [--objects box,heart]
        [--etas 0.1] [--seeds 3] [--noiseless] [--out DIR]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from tipdrake import paper
from tipdrake.reproduce.pipeline import render_outputs
from tipdrake.reproduce.report import RESULTS_CSV
from tipdrake.reproduce.results import write_results
from tipdrake.reproduce.sweep import plan, run_sweep


def _pct(x: float) -> str:
    return f"{100 * x:+6.2f}%" if math.isfinite(x) else "   n/a "


def _mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if len(finite) == len(values) and finite else math.nan


def _accuracy(rows: list[dict]) -> float:
    """Mean over the runs of the larger of |m| and |z_c| relative error (NaN if any run
    has no estimate: a refused run is not accurate)."""
    return _mean([max(abs(r["rel_error_mass"]), abs(r["rel_error_z_c"])) for r in rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=None, help="processes (default: all CPUs)")
    parser.add_argument("--objects", default=",".join(paper.OBJECTS))
    parser.add_argument("--etas", default=",".join(f"{e:g}" for e in paper.ETAS))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--noiseless", action="store_true", help="ideal sensors")
    parser.add_argument("--out", help="keep results.csv, logs and report.md here")
    args = parser.parse_args()
    objects = [o for o in args.objects.split(",") if o]
    etas = [float(e) for e in args.etas.split(",") if e]
    seeds = range(args.seeds)
    specs = plan(
        quick=False, objects=objects, etas=etas, seeds=args.seeds, noiseless=args.noiseless
    )
    out = Path(args.out) if args.out else None
    start = time.perf_counter()
    rows = run_sweep(specs, jobs=args.jobs, trials_dir=out / "trials" if out else None)
    elapsed = time.perf_counter() - start
    by_key = {(r["object"], r["eta"], r["controller"], r["seed"]): r for r in rows}

    print(
        f"\n{'object':<11}{'eta':>5}  {'ctrl':<9}{'status':<9}{'m':>8}{'z_c':>8}{'theta*':>8}"
        f"{'fit ms':>8}{'cycle s':>9}{'paper s':>9}{'wall s':>8}{'RTF':>6}"
    )
    ratios, gaps = [], []
    for obj in objects:
        for eta in etas:
            timing = paper.timing(obj, eta)
            theirs = timing.cycle_s if timing and timing.cycle_s else math.nan
            for ctrl in ("mpc", "constant"):
                for seed in seeds:
                    r = by_key[(obj, eta, ctrl, seed)]
                    print(
                        f"{obj:<11}{eta:>5g}  {ctrl:<9}{r['status']:<9}"
                        f"{_pct(r['rel_error_mass'])}{_pct(r['rel_error_z_c'])}"
                        f"{_pct(r['rel_error_theta_star'])}{r['fit_ms']:>8.1f}"
                        f"{r['cycle_s']:>9.2f}{theirs:>9.2f}{r['wall_s']:>8.1f}"
                        f"{r['real_time_factor']:>6.2f}"
                    )
                    if r["status"] != "ok":
                        print(f"{'':<18}reason: {r['reason']}")
            mpc = [by_key[(obj, eta, "mpc", s)] for s in seeds]
            const = [by_key[(obj, eta, "constant", s)] for s in seeds]
            ratio = _mean([m["cycle_s"] for m in mpc]) / _mean([c["cycle_s"] for c in const])
            if math.isfinite(ratio):
                ratios.append(ratio)
            err_mpc, err_const = _accuracy(mpc), _accuracy(const)
            gap = err_mpc - err_const
            if math.isfinite(gap):
                gaps.append(gap)
            print(
                f"{'':<18}cycle MPC / constant = {ratio:.2f}; max(|m|, |z_c|) error MPC "
                f"{100 * err_mpc:.2f} % vs constant {100 * err_const:.2f} % "
                f"({100 * gap:+.2f} points)"
            )
    if ratios:
        print(
            f"\nMPC / constant cycle ratio: median {sorted(ratios)[len(ratios) // 2]:.2f}, "
            f"range {min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} pairs"
        )
    if gaps:
        worse = [g for g in gaps if g > 0]
        print(
            f"MPC accuracy equal or better on {len(gaps) - len(worse)} of {len(gaps)} pairs"
            + (
                f"; worse by {100 * min(worse):.2f}-{100 * max(worse):.2f} points on the others"
                if worse
                else ""
            )
            + (" (ideal sensors)" if args.noiseless else f" ({args.seeds} seed(s), noisy)")
        )
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"{len(rows)} runs, {ok} ok, sweep wall-clock {elapsed / 60:.1f} min")
    if out is not None:
        write_results(rows, out / RESULTS_CSV)
        print(f"report: {render_outputs(out)}")


if __name__ == "__main__":
    main()
