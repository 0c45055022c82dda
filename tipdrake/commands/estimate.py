"""`tipdrake estimate NAME.csv|PROBE.json [--json] [--plot fit.png]`: estimate from a
recorded trial, or jointly from a probe set (tipdrake-probe/1: several faces of one object).

Exit codes: 0 estimate made, 1 the data was refused (the reason is printed), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tipdrake.errors import UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="estimate m, z_c and theta* from a recorded trial log (NAME.csv + NAME.json), "
        "or m and the 3-D CoM from a probe set (PROBE.json)",
        description="Estimate mass, CoM height and toppling angle from one push-retract "
        "trial in the tipdrake-trial/1 format, or mass and the full 3-D CoM jointly from the "
        "trials of a tipdrake-probe/1 set (pushes on several faces; no planar CoM needed). "
        "Exit code 0: estimate made; 1: data refused (reason printed); 2: bad input.",
    )
    p.add_argument(
        "trial",
        help="NAME.csv (its sidecar NAME.json must sit beside it) or PROBE.json",
    )
    p.add_argument("--json", action="store_true", help="print the JSON result instead of a table")
    p.add_argument("--plot", metavar="PNG", help="write the torque-angle fit plot here")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    # The inputs are read and checked before the estimator's imports (scipy.signal and
    # scipy.stats alone take most of a second), so bad input is answered at once.
    from tipdrake.trial import read_trial

    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise UsageError(f"--plot {args.plot}: use a .png, .pdf or .svg file name")
    from tipdrake.probe import is_probe_file

    if is_probe_file(args.trial):
        return _run_probe(args)
    trial = read_trial(args.trial)
    from tipdrake.estimation.estimate import estimate
    from tipdrake.report import estimate_table

    est = estimate(trial)
    if args.plot:
        from tipdrake.plots import plot_fit

        plot_fit(
            est,
            args.plot,
            title=f"{trial.meta.object or Path(args.trial).stem}",
            gravity=trial.meta.gravity,
        )
    if args.json:
        print(json.dumps(est.to_json(), indent=2))
    else:
        label = (
            f"trial {args.trial}: {trial.meta.object or 'object'}, {len(trial)} samples at "
            f"{trial.sample_rate:.0f} Hz over {trial.t[-1] - trial.t[0]:.1f} s"
        )
        print(estimate_table(est, label))
        if args.plot:
            print(f"plot: {args.plot}")
    return 0 if est.ok else 1


def _run_probe(args: argparse.Namespace) -> int:
    from tipdrake.probe import read_probe

    probe = read_probe(args.trial)
    from tipdrake.estimation.probe_fit import estimate_probe
    from tipdrake.report import probe_table

    est = estimate_probe(probe)
    if args.plot:
        from tipdrake.plots import plot_probe

        plot_probe(est, probe, args.plot, title=probe.object or Path(args.trial).stem)
    if args.json:
        print(json.dumps(est.to_json(), indent=2))
    else:
        label = f"probe {args.trial}: {probe.object or 'object'}, {len(probe.trials)} trials"
        print(probe_table(est, label))
        if args.plot:
            print(f"plot: {args.plot}")
    return 0 if est.ok else 1
