"""`tipdrake run`: one push-retract trial on the real arm (EGM + Net F/T + a tilt source).

Exit codes as `simulate`: 0 estimate made (or, with --dry-run, everything ready), 1 refused
(not ready, a fault, or the data; the reason is printed as one line), 2 bad input.
"""

import argparse
import json
import sys
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.files import prepare_output_dir
from tipdrake.progress import progress_line


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the push-retract experiment on the real IRB120 (or the egm-sim emulators)",
        description="Check the robot (EGM), the Net F/T and the tilt stream at the addresses "
        "of --scenario, then run one push-retract trial in real time and estimate m, z_c and "
        "theta*. Nothing moves unless every check passes. Exit code 0: estimate made (with "
        "--dry-run: ready); 1: refused (reason printed); 2: bad input.",
    )
    p.add_argument(
        "--scenario",
        required=True,
        metavar="YAML",
        help="hardware scenario (models/scenarios/hardware.yaml: loopback defaults)",
    )
    p.add_argument(
        "--dry-run", action="store_true", help="check addresses and states, then stop (no motion)"
    )
    p.add_argument("--eta", type=float, default=None, help="override the scenario's eta (0..1)")
    p.add_argument(
        "--controller", choices=("mpc", "constant"), default=None, help="override the controller"
    )
    p.add_argument("--out", metavar="DIR", help="write trial.csv + trial.json and fit.png here")
    p.add_argument("--json", action="store_true", help="print the JSON result instead of a table")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if not Path(args.scenario).is_file():
        raise UsageError(f"--scenario {args.scenario}: file not found")
    if args.eta is not None:
        from tipdrake.eta import validate_eta

        try:
            validate_eta(args.eta, "--eta")
        except ValueError as e:
            raise UsageError(str(e)) from None

    from tipdrake.hardware.run import LoadHardwareScenario, run_hardware

    scenario = LoadHardwareScenario(filename=args.scenario)
    if args.eta is not None:
        scenario.hardware.eta = args.eta
    if args.controller is not None:
        scenario.hardware.controller = args.controller
    progress = progress_line(f"running {scenario.object}")
    # Made only when the run starts (every check passed): bad input or a refusal leaves no
    # empty directory behind, and a path that cannot be written still stops before motion.
    out_dir: Path | None = None

    def make_out_dir() -> None:
        nonlocal out_dir
        out_dir = prepare_output_dir(args.out)

    result = run_hardware(
        scenario,
        dry_run=args.dry_run,
        progress=None if args.json else progress,
        on_start=make_out_dir if args.out else None,
    )
    if result.trial is not None and not args.json:
        print(file=sys.stderr)
    if out_dir is not None and result.trial is not None:
        _write_outputs(out_dir, result)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        print(_table(result, scenario))
    return 0 if result.status == "ok" else 1


def _table(result, scenario) -> str:
    import numpy as np

    from tipdrake.report import estimate_table

    hw = scenario.hardware
    head = f"{scenario.object}: eta {hw.eta:g}, controller {hw.controller}"
    lines = [head + (" (dry run)" if result.dry_run else "")]
    lines.append(
        f"status: {result.status.upper()}" + (f" — {result.reason}" if result.reason else "")
    )
    if result.check is not None:
        c = result.check
        lines += [f"  EGM      {c.egm}", f"  Net F/T  {c.netft}", f"  tilt     {c.tilt}"]
        if np.isfinite(c.joints_error_deg):
            lines.append(f"  joints   {c.joints_error_deg:.3f} deg from q0 at most")
    if result.online is not None:
        lines += ["", estimate_table(result.online, "online estimate (in the loop):")]
    if result.offline is not None:
        lines += ["", estimate_table(result.offline, "offline refit of the recorded log:")]
        lines.append(
            f"cycle {result.cycle_s:.1f} s   max measured tilt "
            f"{np.rad2deg(result.max_theta):.2f} deg   ran {result.sim_s:.1f} s "
            f"in {result.wall_s:.1f} s wall"
        )
    if result.fault:
        lines.append(f"safety: {result.fault}")
    return "\n".join(lines)


def _write_outputs(out_dir: Path, result) -> None:
    from tipdrake.plots import plot_fit
    from tipdrake.trial import write_trial

    out_dir.mkdir(parents=True, exist_ok=True)
    write_trial(result.trial, out_dir / "trial")
    if result.offline is not None and result.offline.ok:
        plot_fit(result.offline, out_dir / "fit.png", title=result.trial.meta.object or "")
