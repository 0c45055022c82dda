"""`tipdrake estimate NAME.csv [--json] [--plot fit.png]`: estimate from a recorded trial.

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
        help="estimate m, z_c and theta* from a recorded trial log (NAME.csv + NAME.json)",
        description="Estimate mass, CoM height and toppling angle from one push-retract "
        "trial in the tipdrake-trial/1 format. Exit code 0: estimate made; 1: data refused "
        "(reason printed); 2: bad input.",
    )
    p.add_argument("trial", help="NAME.csv (its sidecar NAME.json must sit beside it)")
    p.add_argument("--json", action="store_true", help="print the JSON result instead of a table")
    p.add_argument("--plot", metavar="PNG", help="write the torque-angle fit plot here")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from tipdrake.estimation.estimate import estimate
    from tipdrake.report import estimate_table
    from tipdrake.trial import read_trial

    if args.plot and Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
        raise UsageError(f"--plot {args.plot}: use a .png, .pdf or .svg file name")
    trial = read_trial(args.trial)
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
