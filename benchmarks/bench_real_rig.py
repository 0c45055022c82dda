"""The offline estimate on real-rig synthetic trials: accuracy and interval coverage.

    python benchmarks/bench_real_rig.py [--n 100] [--seed 0]

Random objects (tipdrake.synthetic.random_object) pushed at the real rig's eta 0.45-0.72
with a real rig's tag tracker (RealRigTag: latency 85-130 ms not logged, 0.02-0.03 deg, 25
of 30 frames, its camera 3-11 deg off the pivot axis), base (RealRigSupport: lift-off up to
2-2.5 deg) and arm (RealRigArm: yielding 0-1.7 mm/N), in two sets:
- measurement effects only: the priors (com_xy, pivot) exact;
- priors off as well: com_xy drawn off by 2 mm and the pivot by 3 mm per axis (1 SD),
  declared in the sidecar as com_xy_sd and pivot_sd.
Prints, per set, the median and p95 |error| of m and z_c, the share of 95 % intervals that
cover the truth for m, z_c and theta*, and the median interval against what the declared
priors alone imply (sd(d) / d of m).
"""

from __future__ import annotations

import argparse

import numpy as np

from tipdrake.estimation.estimate import estimate
from tipdrake.synthetic import (
    RealRigArm,
    RealRigSupport,
    SyntheticConfig,
    make_trial,
    random_object,
    real_rig_config,
)

COM_SD, PIVOT_SD = 0.002, 0.003


def run_set(n: int, seed: int, priors_off: bool) -> dict:
    rng = np.random.default_rng(seed)
    errors, covered, widths, refused = [], [], [], []
    for i in range(n):
        obj = random_object(rng)
        base = SyntheticConfig(eta=float(rng.uniform(0.45, 0.72)))
        config = real_rig_config(rng, base=base, support=RealRigSupport(), arm=RealRigArm())
        trial = make_trial(obj, config, seed=seed + i)
        d_true = trial.meta.geometry().d
        if priors_off:
            trial.meta.com_xy = trial.meta.com_xy + rng.normal(0.0, COM_SD, 2)
            trial.meta.pivot_point = trial.meta.pivot_point + rng.normal(0.0, PIVOT_SD, 3)
            trial.meta.com_xy_sd, trial.meta.pivot_sd = COM_SD, PIVOT_SD
        e = estimate(trial)
        if not e.ok:
            refused.append(e.reason)
            continue
        rel = e.rel_error()
        c = e.combined
        errors.append((abs(rel["mass"]), abs(rel["z_c"])))
        covered.append(
            [
                lo <= e.truth[k] <= hi
                for k, (lo, hi) in (
                    ("mass", c.mass_ci95),
                    ("z_c", c.z_c_ci95),
                    ("theta_star", c.theta_star_ci95),
                )
            ]
        )
        rel_sd = (c.mass_ci95[1] - c.mass_ci95[0]) / (2 * 1.959964 * c.mass)
        widths.append(rel_sd / (np.hypot(COM_SD, PIVOT_SD) / d_true) if priors_off else rel_sd)
    errors, covered = np.array(errors), np.array(covered)
    return {
        "n": len(errors),
        "refused": refused,
        "median": np.median(errors, axis=0),
        "p95": np.quantile(errors, 0.95, axis=0),
        "coverage": covered.mean(axis=0),
        "width": float(np.median(widths)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for label, priors_off in (("measurement effects only", False), ("priors off by 1 SD", True)):
        r = run_set(args.n, args.seed, priors_off)
        width = (
            f"median interval {r['width']:.2f}x what the priors alone imply"
            if priors_off
            else f"median mass SD {100 * r['width']:.2f} %"
        )
        print(
            f"{label}: {r['n']} estimates, {len(r['refused'])} refused; |error| median "
            f"m {100 * r['median'][0]:.2f} % z_c {100 * r['median'][1]:.2f} %, p95 "
            f"m {100 * r['p95'][0]:.2f} % z_c {100 * r['p95'][1]:.2f} %; 95 % CI coverage "
            f"m {r['coverage'][0]:.2f} z_c {r['coverage'][1]:.2f} theta* {r['coverage'][2]:.2f}; "
            f"{width}"
        )
        for reason in r["refused"]:
            print(f"  refused: {reason}")


if __name__ == "__main__":
    main()
