"""`tipdrake probe`: m and the full 3-D CoM of an unknown object, from pushes on several faces.

Plans first (placement, faces, reach with a tilting tool, the force cap, tipping before
sliding, eta) and prints the plan; refuses with the reason when no two opposite faces can
be pushed. Then runs every push in the closed loop and fits them jointly
(tipdrake-probe/1). Exit codes: 0 estimate made, 1 refused (reason printed), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.eta import DEFAULT_ETA
from tipdrake.files import prepare_output_dir


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "probe",
        help="push several faces of an object in Drake and estimate m and its 3-D CoM",
        description="Plan and run pushes on several side faces of one object (no planar CoM "
        "needed): each tips it about the opposite bottom edge, and a joint fit gives the "
        "mass, the CoM in W and in the object's own frame, and each edge's theta*. Exit "
        "code 0: estimate made; 1: refused (reason printed); 2: bad input.",
    )
    p.add_argument("--object", default="box", help="box, heart, flashlight, monitor, or PATH.sdf")
    p.add_argument(
        "--faces",
        default="-y,+y,-x",
        help="faces to push, by outward normal in W at rest (default -y,+y,-x: two opposite "
        "faces give m, the third the other planar coordinate)",
    )
    p.add_argument(
        "--scenario",
        metavar="YAML",
        help="a scenario file for friction, table, sensors... (models/scenarios/*.yaml); "
        "--object overrides its object, the plan its object pose, push direction and q0",
    )
    p.add_argument(
        "--eta", type=float, default=DEFAULT_ETA, help="safety margin of every push (0..1)"
    )
    p.add_argument("--controller", choices=("mpc", "constant"), default="mpc")
    p.add_argument(
        "--tilt",
        choices=("vision", "truth"),
        default="vision",
        help="vision (default): camera0 along each push's pivot axis reads a tag facing it "
        "(the station adds one where the model has none); truth: the object's pose with the "
        "tag noise model",
    )
    p.add_argument(
        "--tool-cone",
        type=float,
        default=30.0,
        metavar="DEG",
        help="how far the tool may tilt from horizontal to reach a face (default 30)",
    )
    p.add_argument(
        "--width-sd",
        type=float,
        default=0.5,
        metavar="MM",
        help="1 SD of the ruler's width between opposite edges, mm (default 0.5)",
    )
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--out", metavar="DIR", help="write PROBE.json, the trials and probe.png here")
    p.add_argument("--json", action="store_true", help="print the JSON result instead of a table")
    p.add_argument("--meshcat", action="store_true", help="show the pushes live in Meshcat")
    p.add_argument(
        "--plan-only", action="store_true", help="print the plan and stop before any motion"
    )
    p.set_defaults(handler=run)


def _check_args(args: argparse.Namespace) -> float:
    from tipdrake.eta import validate_eta

    try:
        eta = validate_eta(args.eta, "--eta")
    except ValueError as e:
        raise UsageError(str(e)) from None
    if not 0.0 <= args.tool_cone <= 60.0:
        raise UsageError(f"--tool-cone {args.tool_cone:g}: use 0..60 degrees")
    if not (math.isfinite(args.width_sd) and args.width_sd >= 0.0):
        raise UsageError(f"--width-sd {args.width_sd:g}: must be a non-negative length (mm)")
    return eta


def run(args: argparse.Namespace) -> int:
    from tipdrake.probe_plan import parse_faces

    eta = _check_args(args)
    faces = parse_faces(args.faces)
    from tipdrake.commands.simulate import scenario_from_args
    from tipdrake.probe_plan import plan_probe

    base = scenario_from_args(args)
    print(f"planning {Path(base.object).name}: placement, reach, force, eta ...", file=sys.stderr)
    plan = plan_probe(base, faces, eta, args.controller, math.radians(args.tool_cone))
    lines = plan.lines() + [f"note: {f.face} face: {f.note}" for f in plan.pushable if f.note]
    refusal = plan.refusal()
    if args.json and (refusal or args.plan_only):
        out = {"status": "refused", "reason": f"not attempted: {refusal}"} if refusal else {}
        print(json.dumps({**out, "plan": plan.to_json()}, indent=2))
        return 1 if refusal else 0
    print("\n".join(lines), file=sys.stderr if args.json else sys.stdout)
    if refusal:
        print(f"status: REFUSED — not attempted: {refusal}")
        return 1
    if args.plan_only:
        return 0
    # Created once the plan stands, so a refused or bad run leaves no directory.
    out_dir = prepare_output_dir(args.out) if args.out else None
    meshcat = None
    if args.meshcat:
        from tipdrake.replay import StartHeadlessMeshcat

        meshcat = StartHeadlessMeshcat()
        print(f"meshcat: {meshcat.web_url()}", file=sys.stderr)
    from tipdrake.probe_run import run_probe

    n = len(plan.pushable)

    def progress(k: int, face: str, t: float, phase: str) -> None:
        print(
            f"\rpush {k + 1}/{n} ({face} face): t = {t:5.1f} s  {phase:<13}",
            end="",
            file=sys.stderr,
            flush=True,
        )

    run = run_probe(plan, args.seed, args.width_sd * 1e-3, meshcat, progress, args.tilt)
    print(file=sys.stderr)
    if run.toppled:
        face = next(p.face for p in run.pushes if p.toppled)
        reason = f"the object toppled on the {face} face's push; the probe stopped there"
        if args.json:
            pushes = [p.to_json() for p in run.pushes]
            out = {"status": "refused", "reason": reason, "plan": plan.to_json(), "pushes": pushes}
            print(json.dumps(out, indent=2))
        else:
            print(f"status: REFUSED — {reason}")
        return 1
    if out_dir is not None:
        _write(out_dir, run)
    est = run.estimate
    if args.json:
        out = est.to_json()
        out.update(
            {
                "com_object": run.com_object(),
                "truth_com_object": [float(v) for v in run.com_object_truth],
                "plan": plan.to_json(),
                "pushes": [p.to_json() for p in run.pushes],
            }
        )
        print(json.dumps(out, indent=2))
    else:
        print(_report(run))
        if out_dir is not None:
            print(f"wrote {out_dir}/PROBE.json, trial_K.csv/.json, probe.png")
    return 0 if est.ok else 1


def _report(run) -> str:
    from tipdrake.report import probe_table

    lines = []
    for p in run.pushes:
        state = p.status.upper() + (f" — {p.reason}" if p.reason else "")
        lines.append(
            f"push {p.face}: {state}, cycle {p.cycle_s:.1f} s, max tilt "
            f"{math.degrees(p.max_theta):.1f} deg, {p.tilt} tilt error "
            f"{math.degrees(p.tilt_rms):.2f} deg rms"
        )
    lines.append(probe_table(run.estimate, f"joint estimate: {run.plan.object}"))
    obj = run.com_object()
    shown = ", ".join("-" if c is None else f"{1e3 * c:.2f}" for c in obj)
    truth = ", ".join(f"{1e3 * c:.2f}" for c in run.com_object_truth)
    lines.append(f"com in the object's frame: ({shown}) mm; model ({truth}) mm")
    return "\n".join(lines)


def _write(out_dir: Path, run) -> None:
    from tipdrake.plots import plot_probe
    from tipdrake.probe import read_probe, write_probe

    probe = run.probe
    path = write_probe(
        probe.trials, out_dir / "PROBE.json", probe.widths, probe.object, probe.truth
    )
    plot_probe(run.estimate, read_probe(path), out_dir / "probe.png", title=probe.object or "")
