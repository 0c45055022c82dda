"""`tipdrake run`: one push-retract trial on the real arm (EGM + Net F/T + a tilt source),
or with --probe the pushes on several faces that give m and the 3-D CoM (tipdrake.hardware.probe).

Exit codes as `simulate`: 0 estimate made (or, with --dry-run, everything ready), 1 refused
(not ready, a fault, declined, or the data; the reason is printed as one line), 2 bad input.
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
    probe = p.add_argument_group(
        "probe",
        "--probe: plan the pushes of `tipdrake probe` for the scenario's object, then, face by "
        "face, print where the object and the arm must be (a RAPID jointtarget for MoveAbsJ), "
        "ask the operator to confirm, and run that push; the joint fit gives m and the 3-D "
        "CoM. tipdrake never moves the arm between faces. --dry-run checks the links and the "
        "first face's start. --out writes trial_K.csv/.json, PROBE.json and probe.png.",
    )
    probe.add_argument("--probe", action="store_true", help="push several faces (see above)")
    probe.add_argument("--faces", default="-y,+y,-x", help="faces to push (default -y,+y,-x)")
    probe.add_argument(
        "--tool-cone", type=float, default=30.0, metavar="DEG", help="tool tilt allowed (30)"
    )
    probe.add_argument(
        "--width-sd", type=float, default=0.5, metavar="MM", help="1 SD of the widths (0.5 mm)"
    )
    probe.add_argument("--yes", action="store_true", help="confirm every face without asking")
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
    if args.probe:
        return _run_probe(args, scenario)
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


def _run_probe(args: argparse.Namespace, scenario) -> int:
    import math

    from tipdrake.hardware.probe import face_instructions, plan_hardware_probe, run_hardware_probe
    from tipdrake.probe_plan import parse_faces

    if not 0.0 <= args.tool_cone <= 60.0:
        raise UsageError(f"--tool-cone {args.tool_cone:g}: use 0..60 degrees")
    if not (math.isfinite(args.width_sd) and args.width_sd >= 0.0):
        raise UsageError(f"--width-sd {args.width_sd:g}: must be a non-negative length (mm)")
    faces = parse_faces(args.faces)
    say = sys.stderr if args.json else sys.stdout
    plan = plan_hardware_probe(scenario, faces, math.radians(args.tool_cone))
    print("\n".join(plan.lines()), file=say)
    print(
        "note: the plan's forces and theta* come from the model's <inertial>; the widths "
        "between opposite edges from its collision geometry (measure them: PROBE.json holds "
        "them for `tipdrake estimate`)",
        file=say,
    )
    if not plan.refusal():
        print("each face in turn (tipdrake does not move the arm between faces):", file=say)
        for face in plan.pushable:
            print(f"  {face_instructions(plan, face)}", file=say)
    out_dir: Path | None = None

    def make_out_dir() -> None:
        nonlocal out_dir
        out_dir = prepare_output_dir(args.out)

    def write_trial_now(k: int, trial) -> None:
        from tipdrake.trial import write_trial

        if out_dir is not None:
            write_trial(trial, out_dir / f"trial_{k}")

    def confirm(face: str) -> bool:
        if args.yes:
            print(f"{face} face: confirmed (--yes)", file=say)
            return True
        try:
            answer = input(f"{face} face: object and arm in place as above? push it [y/N] ")
        except EOFError:
            answer = ""
        return answer.strip().lower() in ("y", "yes")

    progress = progress_line(f"probing {scenario.object}")
    result = run_hardware_probe(
        plan,
        confirm,
        dry_run=args.dry_run,
        width_sd=args.width_sd * 1e-3,
        progress=None if args.json else progress,
        on_start=make_out_dir if args.out else None,
        on_trial=write_trial_now,
    )
    if out_dir is not None and result.probe is not None:
        _write_probe(out_dir, result)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
    else:
        print(_probe_report(result))
    return 0 if result.status == "ok" else 1


def _probe_report(result) -> str:
    from tipdrake.report import probe_table

    lines = [
        f"push {face}: {r.status.upper()}"
        + (f" — {r.reason}" if r.reason else "")
        + (f", cycle {r.cycle_s:.1f} s" if r.trial is not None else "")
        for face, r in result.pushes
    ]
    if result.estimate is not None:
        lines.append(probe_table(result.estimate, f"joint estimate: {result.plan.object}"))
    head = "status: " + result.status.upper() + (" (dry run)" if result.dry_run else "")
    lines.append(head + (f" — {result.reason}" if result.reason else ""))
    return "\n".join(lines)


def _write_probe(out_dir: Path, result) -> None:
    from tipdrake.plots import plot_probe
    from tipdrake.probe import read_probe, write_probe_index

    probe = result.probe
    # The trials are on disk already (written as each push came in).
    names = [f"trial_{k}.csv" for k in range(len(probe.trials))]
    path = write_probe_index(out_dir / "PROBE.json", names, probe.widths, probe.object)
    plot_probe(result.estimate, read_probe(path), out_dir / "probe.png", title=probe.object or "")
