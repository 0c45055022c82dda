"""`tipdrake simulate`: one closed-loop sub-critical tipping experiment in Drake.

Exit codes: 0 estimate made, 1 refused (feasibility, safety or the data; reason printed),
2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.eta import DEFAULT_ETA
from tipdrake.files import prepare_output_dir
from tipdrake.progress import progress_line

OBJECTS = ("box", "heart", "flashlight", "monitor")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="simulate one push-retract tipping experiment and estimate m, z_c, theta*",
        description="Run the IRB120 push-retract experiment on an object in Drake: the online "
        "estimator triggers the retract at eta * F_max, the safety monitor keeps it from "
        "toppling, and the recorded log is refitted offline. Exit code 0: estimate made; "
        "1: refused (reason printed); 2: bad input.",
    )
    p.add_argument(
        "--object",
        default="box",
        help="box, heart, flashlight, monitor, or PATH.sdf (default: box)",
    )
    p.add_argument(
        "--eta",
        type=float,
        default=DEFAULT_ETA,
        help="safety margin: retract when the force falls to eta * F_max (0..1)",
    )
    p.add_argument(
        "--controller",
        choices=("mpc", "constant"),
        default="mpc",
        help="mpc: speed-scheduled push (default); constant: the paper's 5 mm/s",
    )
    p.add_argument(
        "--tilt",
        choices=("truth", "vision"),
        default=None,
        help="tilt from AprilTag detection on the simulated 30 fps camera (vision, the "
        "default for an object with a tag) or from the object's pose with the tag noise "
        "model (truth: no rendering, faster; the default for an SDF without a tag)",
    )
    p.add_argument(
        "--scenario",
        metavar="YAML",
        help="a scenario file (models/scenarios/*.yaml); --object overrides its object",
    )
    p.add_argument(
        "--out", metavar="DIR", help="write trial.csv + trial.json, fit.png and replay.html here"
    )
    p.add_argument("--json", action="store_true", help="print the JSON result instead of a table")
    p.add_argument(
        "--meshcat", action="store_true", help="show the run live in Meshcat (prints the URL)"
    )
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.set_defaults(handler=run)


def scenario_from_args(args):
    """--scenario's file (its object replaced by --object when one is given), else the
    object's own scenario."""
    from tipdrake.station import LoadScenario

    if args.scenario:
        if not Path(args.scenario).is_file():
            raise UsageError(f"--scenario {args.scenario}: file not found")
        scenario = LoadScenario(filename=args.scenario)
        if args.object != "box" or not args.scenario:
            scenario.object = args.object
        return scenario
    return object_scenario(args.object, "--object")


def object_scenario(obj: str, flag: str):
    """The scenario for a catalogue object (its models/scenarios file) or a user SDF (the
    default scenario with that object); UsageError naming `flag` otherwise."""
    from tipdrake.objects import models_dir
    from tipdrake.station import LoadScenario

    if obj in OBJECTS:
        return LoadScenario(filename=str(models_dir() / "scenarios" / f"{obj}.yaml"))
    if not obj.endswith(".sdf"):
        raise UsageError(f"{flag} {obj}: use one of {', '.join(OBJECTS)} or a .sdf path")
    if not Path(obj).is_file():
        raise UsageError(f"{flag} {obj}: file not found")
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / "default.yaml"))
    scenario.object = str(Path(obj).resolve())
    return scenario


def _tilt_source(requested: str | None, scenario) -> str:
    """--tilt as given; by default vision. A model without a tag facing camera0 gets one from
    the station (with a note), so any SDF is watched by the camera; where no plate fits
    (too low, or the line of sight misses the object) the default falls back to truth with
    a note, and vision asked for is bad input: the camera would see nothing to measure."""
    from tipdrake.objects import resolve_object
    from tipdrake.station import camera_tag

    if requested == "truth":
        return requested
    _, sdf_path, _ = resolve_object(scenario.object)
    tag = camera_tag(scenario)
    if tag is not None:
        if tag.added:
            p = tag.X_OT.translation()
            print(
                f"note: {Path(sdf_path).name} has no AprilTag facing camera0: the station adds "
                f"tag36h11 #0 on its camera-side face at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m "
                "in the model frame",
                file=sys.stderr,
            )
        return "vision"
    if requested == "vision":
        raise UsageError(
            f"--tilt vision: camera0 can see no tag on {sdf_path} (none faces it, and the "
            "object is too low or its camera-side face misses the line of sight); use --tilt truth"
        )
    print(
        f"note: camera0 can see no tag on {Path(sdf_path).name}: the tilt comes from the "
        "object's pose with the tag noise model (--tilt truth)",
        file=sys.stderr,
    )
    return "truth"


def run(args: argparse.Namespace) -> int:
    from tipdrake.eta import validate_eta

    try:
        eta = validate_eta(args.eta, "--eta")
    except ValueError as e:
        raise UsageError(str(e)) from None

    from tipdrake.closed_loop import TrialConfig, check_eta, check_feasibility
    from tipdrake.experiments import run_trial
    from tipdrake.report import simulate_table

    scenario = scenario_from_args(args)
    config = TrialConfig(
        scenario=scenario,
        eta=eta,
        controller=args.controller,
        tilt=_tilt_source(args.tilt, scenario),
        seed=args.seed,
    )
    verdict = check_feasibility(config)
    eta_verdict = check_eta(config)
    refusal = verdict.reason if not verdict.feasible else eta_verdict.refused
    if refusal:
        reason = f"not attempted: {refusal}"
        if args.json:
            print(json.dumps({"status": "refused", "reason": reason}, indent=2))
        else:
            print(f"status: REFUSED — {reason}")
        return 1
    if eta_verdict.note:
        print(f"note: {eta_verdict.note}", file=sys.stderr)
        config.eta = eta_verdict.eta
    # Created once the inputs are known good, so a refused or bad run leaves no directory.
    out_dir = prepare_output_dir(args.out) if args.out else None

    meshcat = None
    if args.meshcat or out_dir is not None:
        from tipdrake.replay import StartHeadlessMeshcat

        meshcat = StartHeadlessMeshcat()
        if args.meshcat:
            print(f"meshcat: {meshcat.web_url()}", file=sys.stderr)
    progress = progress_line(f"simulating {scenario.object}")

    result, trial_diagram, _ = run_trial(config, meshcat=meshcat, progress=progress)
    print(file=sys.stderr)
    if out_dir is not None:
        _write_outputs(out_dir, result, trial_diagram, meshcat)
    if args.json:
        out = result.to_json()
        if eta_verdict.note:
            out["eta_requested"] = eta
            out["notes"] = [eta_verdict.note, *out.get("notes", [])]
        print(json.dumps(out, indent=2))
    else:
        print(simulate_table(result, config))
        if out_dir is not None:
            print(f"wrote {out_dir}/trial.csv, trial.json, fit.png, replay.html")
    return 0 if result.status == "ok" else 1


def _write_outputs(out_dir: Path, result, trial_diagram, meshcat) -> None:
    from tipdrake.plots import plot_fit
    from tipdrake.replay import WriteReplayHtml
    from tipdrake.trial import write_trial

    out_dir.mkdir(parents=True, exist_ok=True)
    write_trial(result.trial, out_dir / "trial")
    plot_fit(result.offline, out_dir / "fit.png", title=result.trial.meta.object or "")
    WriteReplayHtml(trial_diagram.station, meshcat, out_dir / "replay.html")
