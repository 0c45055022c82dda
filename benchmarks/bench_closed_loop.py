"""Closed loop, every object x eta: MPC vs the paper's constant 5 mm/s on the same run.

Runs the 12 (object, eta) pairs of the paper with both controllers (--seeds seeds, default
1: 24 closed-loop simulations, as `tipdrake simulate` runs them) on --jobs processes through
the reproduction's sweep runner, then prints per run: status, the combined estimate's
relative errors, fit time, cycle time, wall time and real-time factor (the machine may be
shared: wall times are what was measured, not a property of the code); per pair: the MPC /
constant cycle ratio and the accuracy of each controller, the larger of |m| and |z_c| error
(mean over the seeds; from two seeds on, with the standard error of the per-seed gap, seed i
being the same sensor-noise stream for both controllers); and how many pairs the MPC matches
or beats. With --noiseless the sensors are ideal (tipdrake.experiments.ideal_sensors): the
systematic error alone, which a few noisy seeds cannot resolve. With --out the runs'
results.csv, logs and report.md are kept.

--replay-noise N (with --noiseless) then refits each ideal log N times with the sensor noise
model of DESIGN.md added offline, draw i the same for both controllers' logs: on every F/T
sample the residual bias, linear drift, slow wander and white noise of
tipdrake.noise.WrenchNoise (WrenchNoiseConfig's defaults, the simulated sensor's), and on
every camera frame the tag's zero offset and white noise (TiltNoiseConfig). The
trajectories are the noiseless ones: the closed loop's reaction to the noise (a trigger a
few ticks earlier or later) is left out. On three flashlight runs at eta 0.65 (MPC, white
F/T noise) that reaction moved z_c by -0.3, +0.8 and +1.8 points, against a scatter of
1.7 % from the noise itself. So with enough draws (a refit takes ~10 ms: 200 draws of all
24 logs take under a minute) the mean is each controller's bias and the SD its scatter,
which three noisy seeds cannot resolve: a shorter cycle has fewer samples, and the scatter
shows what that costs. Per pair it also prints the MPC's accuracy gap to the constant speed
with its standard error over the draws (draw i adds the same random stream to both logs),
so a gap within 2 SE is one that N draws cannot tell from none. Dropped and flipped frames
are left out; the sweep (`tipdrake reproduce`) has the full noise model in the loop.

    /work/venv/bin/python benchmarks/bench_closed_loop.py [--jobs 2] [--objects box,heart]
        [--etas 0.1] [--seeds 3] [--noiseless [--replay-noise 200]] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from tipdrake import paper
from tipdrake.estimation.estimate import estimate
from tipdrake.estimation.tilt import tag_frames
from tipdrake.noise import TiltNoiseConfig, WrenchNoise, WrenchNoiseConfig
from tipdrake.reproduce.pipeline import render_outputs
from tipdrake.reproduce.report import RESULTS_CSV
from tipdrake.reproduce.results import write_results
from tipdrake.reproduce.sweep import plan, run_sweep
from tipdrake.trial import Trial, read_trial


def _pct(x: float) -> str:
    return f"{100 * x:+6.2f}%" if math.isfinite(x) else "   n/a "


def _mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if len(finite) == len(values) and finite else math.nan


def _larger_error(row: dict) -> float:
    """The larger of a run's |m| and |z_c| relative errors (NaN without an estimate)."""
    return max(abs(row["rel_error_mass"]), abs(row["rel_error_z_c"]))


def _accuracy(rows: list[dict]) -> float:
    """Mean over the runs of the larger of |m| and |z_c| relative error (NaN if any run
    has no estimate: a refused run is not accurate)."""
    return _mean([_larger_error(r) for r in rows])


def _paired_se(mpc: list[dict], const: list[dict]) -> float:
    """Standard error over the seeds of the per-seed accuracy gap (MPC - constant; seed i
    is the same sensor-noise stream for both controllers). NaN below two seeds or if a run
    has no estimate."""
    gaps = [_larger_error(m) - _larger_error(c) for m, c in zip(mpc, const, strict=True)]
    if len(gaps) < 2 or not all(math.isfinite(g) for g in gaps):
        return math.nan
    return float(np.std(gaps, ddof=1) / math.sqrt(len(gaps)))


def _verdict(gaps: list[float], how: str) -> None:
    """How many pairs the MPC matches or beats, and by how much it loses on the others."""
    if not gaps:
        return
    worse = [g for g in gaps if g > 0]
    by = f"{100 * min(worse):.2f}" if worse else ""
    if len(worse) > 1:
        by += f"-{100 * max(worse):.2f}"
    print(
        f"MPC accuracy equal or better on {len(gaps) - len(worse)} of {len(gaps)} pairs"
        + (f"; worse by {by} points on the other{'s' if len(worse) > 1 else ''}" if worse else "")
        + f" ({how})"
    )


def _with_noise(trial: Trial, rng: np.random.Generator) -> Trial:
    """The log with the F/T's bias, drift, wander and white noise on every sample and the
    tag's zero offset and white noise on every camera frame (held between frames, as the
    tilt channel holds them). The noise is drawn in the log's world axes: the model is the
    same on every axis, so the sensor frame's fixed rotation does not change it."""
    force_noise = WrenchNoise(WrenchNoiseConfig(), rng).sample(trial.t)[:, 3:]
    tilt_cfg = TiltNoiseConfig()
    frames = tag_frames(trial.theta, trial.fresh)
    held = np.searchsorted(frames, np.arange(len(trial)), side="right") - 1
    zero = math.radians(rng.uniform(-tilt_cfg.zero_offset_deg, tilt_cfg.zero_offset_deg))
    per_frame = zero + rng.standard_normal(len(frames)) * math.radians(tilt_cfg.sd_deg)
    tilt = np.where(held >= 0, per_frame[np.clip(held, 0, None)], 0.0)
    return dataclasses.replace(trial, theta=trial.theta + tilt, force=trial.force + force_noise)


def _replayed(trial: Trial, draws: int) -> np.ndarray:
    """(draws, 2) relative errors (m, z_c) of refits with noise; NaN where refused."""
    truth = trial.meta.truth
    out = np.full((draws, 2), np.nan)
    for i in range(draws):
        e = estimate(_with_noise(trial, np.random.default_rng(i)))
        if e.ok:
            c = e.combined
            out[i] = c.mass / truth["mass"] - 1.0, c.z_c / truth["z_c"] - 1.0
    return out


def _replay_noise(specs, trials_dir: Path, draws: int) -> None:
    print(
        f"\nnoise replayed on the ideal logs, {draws} draws: mean (bias) +- SD (scatter) of"
        " the relative errors, accuracy = mean of max(|m|, |z_c|)"
    )
    print(f"{'object':<11}{'eta':>5}  {'ctrl':<9}{'m':>16}{'z_c':>16}{'accuracy':>10}{'n':>4}")
    by_pair: dict = {}
    for spec in specs:
        log = trials_dir / f"{spec.name}.csv"
        errors = _replayed(read_trial(log), draws) if log.exists() else np.full((1, 2), np.nan)
        by_pair.setdefault((spec.object, spec.eta), {}).setdefault(spec.controller, []).append(
            errors
        )
    gaps, unresolved = [], []
    for (obj, eta), ctrls in sorted(by_pair.items()):
        acc = {}
        per_draw = {}
        for ctrl in ("mpc", "constant"):
            e = np.concatenate(ctrls[ctrl])
            ok = e[np.all(np.isfinite(e), axis=1)]
            if not len(ok):
                acc[ctrl] = math.nan
                print(f"{obj:<11}{eta:>5g}  {ctrl:<9}{'no estimate':>32}")
                continue
            acc[ctrl] = float(np.mean(np.max(np.abs(ok), axis=1)))
            per_draw[ctrl] = np.max(np.abs(e), axis=1)  # NaN where refused
            mean, sd = 100 * ok.mean(axis=0), 100 * ok.std(axis=0)
            print(
                f"{obj:<11}{eta:>5g}  {ctrl:<9}{mean[0]:>+8.2f} +-{sd[0]:5.2f}"
                f"{mean[1]:>+8.2f} +-{sd[1]:5.2f}{100 * acc[ctrl]:>9.2f}%{len(ok):>4}"
            )
        gap = acc["mpc"] - acc["constant"]
        if math.isfinite(gap):
            gaps.append(gap)
            d = per_draw["mpc"] - per_draw["constant"]
            d = d[np.isfinite(d)]
            se = float(np.std(d) / math.sqrt(len(d))) if len(d) > 1 else math.nan
            print(f"{'':<16}MPC - constant accuracy {100 * gap:+.3f} +- {100 * se:.3f} points (SE)")
            if gap > 0 and not gap > 2.0 * se:
                unresolved.append(f"{obj} {eta:g}")
    _verdict(gaps, "replayed noise")
    if unresolved:
        print(f"within 2 SE of equal (not resolved by {draws} draws): {', '.join(unresolved)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=None, help="processes (default: all CPUs)")
    parser.add_argument("--objects", default=",".join(paper.OBJECTS))
    parser.add_argument("--etas", default=",".join(f"{e:g}" for e in paper.ETAS))
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--noiseless", action="store_true", help="ideal sensors")
    parser.add_argument("--out", help="keep results.csv, logs and report.md here")
    parser.add_argument(
        "--replay-noise",
        type=int,
        default=0,
        metavar="N",
        help="with --noiseless: refit each log N times with sensor noise added",
    )
    args = parser.parse_args()
    if args.replay_noise and not args.noiseless:
        parser.error("--replay-noise needs --noiseless (it adds noise to ideal logs)")
    objects = [o for o in args.objects.split(",") if o]
    etas = [float(e) for e in args.etas.split(",") if e]
    seeds = range(args.seeds)
    specs = plan(
        quick=False, objects=objects, etas=etas, seeds=args.seeds, noiseless=args.noiseless
    )
    out = Path(args.out) if args.out else None
    scratch = tempfile.TemporaryDirectory() if args.replay_noise and out is None else None
    trials_dir = out / "trials" if out else (Path(scratch.name) if scratch else None)
    start = time.perf_counter()
    rows = run_sweep(specs, jobs=args.jobs, trials_dir=trials_dir)
    elapsed = time.perf_counter() - start
    by_key = {(r["object"], r["eta"], r["controller"], r["seed"]): r for r in rows}

    print(
        f"\n{'object':<11}{'eta':>5}  {'ctrl':<9}{'status':<9}{'m':>8}{'z_c':>8}{'theta*':>8}"
        f"{'fit ms':>8}{'cycle s':>9}{'paper s':>9}{'wall s':>8}{'RTF':>6}"
    )
    ratios, gaps, unresolved = [], [], []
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
            se = _paired_se(mpc, const)
            if math.isfinite(gap):
                gaps.append(gap)
                if gap > 0 and math.isfinite(se) and not gap > 2.0 * se:
                    unresolved.append(f"{obj} {eta:g}")
            print(
                f"{'':<18}cycle MPC / constant = {ratio:.2f}; max(|m|, |z_c|) error MPC "
                f"{100 * err_mpc:.2f} % vs constant {100 * err_const:.2f} % "
                f"({100 * gap:+.2f}"
                + (
                    f" +- {100 * se:.2f} points, SE over the seeds)"
                    if math.isfinite(se)
                    else " points)"
                )
            )
    if ratios:
        print(
            f"\nMPC / constant cycle ratio: median {sorted(ratios)[len(ratios) // 2]:.2f}, "
            f"range {min(ratios):.2f}-{max(ratios):.2f} over {len(ratios)} pairs"
        )
    _verdict(gaps, "ideal sensors" if args.noiseless else f"{args.seeds} seed(s), noisy")
    if unresolved:
        print(f"within 2 SE of equal (not resolved by {args.seeds} seeds): {', '.join(unresolved)}")
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"{len(rows)} runs, {ok} ok, sweep wall-clock {elapsed / 60:.1f} min")
    if args.replay_noise:
        _replay_noise(specs, trials_dir, args.replay_noise)
    if scratch is not None:
        scratch.cleanup()
    if out is not None:
        write_results(rows, out / RESULTS_CSV)
        print(f"report: {render_outputs(out)}")


if __name__ == "__main__":
    main()
