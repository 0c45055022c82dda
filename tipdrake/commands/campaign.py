"""`tipdrake campaign`: randomized safety and accuracy trials, on this machine or on Ray.

Exit codes: 0 the campaign finished and nothing toppled; 1 an object toppled or a trial
raised; 2 bad input. A rerun with the same --out resumes: finished trials are skipped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.files import write_text_atomic

CATALOGUE = ("box", "heart", "flashlight", "monitor")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "campaign",
        help="randomized trials over generated objects, frictions, eta and faults",
        description="Run N randomized closed-loop trials in Drake (truth tilt with the "
        "sensor noise model) and write one Parquet row per trial, report.md and figures to "
        "--out. Objects are generated boxes, cylinders, L-shapes and blocks with weighted "
        "inserts (docs/campaigns.md gives the distribution), or catalogue objects. A rerun "
        "with the same --out resumes where it stopped. Exit code 0: finished, nothing "
        "toppled; 1: a topple or a trial error; 2: bad input.",
    )
    p.add_argument("--n", type=int, required=True, help="number of trials")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument(
        "--objects",
        default="random",
        help="random (generated objects, default) or a comma-separated list of catalogue "
        "objects (box,heart,flashlight,monitor)",
    )
    p.add_argument(
        "--faults",
        action="store_true",
        help="inject a fault into half the trials: F/T freeze or spike, tag dropout, "
        "camera stall, a table that lets the object slide, or a lost robot link",
    )
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument(
        "--address",
        help="Ray cluster address (auto or HOST:PORT; default: a local Ray instance)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="worker processes (default: the CPU count; with Ray and no --address, the "
        "local instance's CPUs)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="campaign directory")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(handler=run)


def _objects(value: str) -> tuple[str, ...]:
    if value == "random":
        return ()
    names = tuple(x.strip() for x in value.split(",") if x.strip())
    unknown = [x for x in names if x not in CATALOGUE]
    if not names or unknown:
        raise UsageError(
            f"--objects {value!r}: expected random or a list of {', '.join(CATALOGUE)}"
        )
    return names


def _progress(total: int, initial: int):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="trial", file=sys.stderr, dynamic_ncols=True)


def run(args: argparse.Namespace) -> int:
    if args.n <= 0:
        raise UsageError(f"--n must be a positive number of trials, got {args.n}")
    if args.jobs is not None and args.jobs <= 0:
        raise UsageError(f"--jobs must be positive, got {args.jobs}")
    if args.address and args.engine != "ray":
        raise UsageError("--address is for --engine ray")
    objects = _objects(args.objects)

    from tipdrake.campaign import engine, store
    from tipdrake.ray_tasks import require_ray

    if args.engine == "ray":
        require_ray()  # before anything is written
    from tipdrake.campaign.objects import object_sdf
    from tipdrake.campaign.plan import draw_spec
    from tipdrake.campaign.report import summary, write_report

    out = Path(args.out)
    settings = {"seed": args.seed, "objects": args.objects, "faults": bool(args.faults)}
    store.open_campaign(out, {**settings, "n": args.n})
    done = store.finished(out)
    specs = [draw_spec(args.seed, i, objects, args.faults) for i in range(args.n) if i not in done]
    objects_dir = out / "objects"
    for spec in specs:  # every generated object is kept, to rerun or inspect a trial
        if spec.object is not None:
            write_text_atomic(objects_dir / f"{spec.object.name}.sdf", object_sdf(spec.object))
    counts = {"refused": 0, "toppled": 0, "error": 0}
    bar = _progress(args.n, len(done & set(range(args.n))))

    def on_row(row: dict) -> None:
        store.write_row(out, row)
        counts["refused"] += row["status"] == "refused"
        counts["toppled"] += bool(row["toppled"])
        counts["error"] += row["status"] == "error"
        bar.set_postfix(counts, refresh=False)
        bar.update(1)

    jobs = args.jobs or os.cpu_count() or 1
    try:
        if args.engine == "ray":
            engine.run_ray(specs, args.address, args.jobs, on_row)
        else:
            engine.run_local(specs, objects_dir, min(jobs, max(len(specs), 1)), on_row)
    finally:
        bar.close()
    rows = [r for r in store.merge(out).to_pylist() if r["index"] < args.n]
    report = write_report(rows, out, settings)
    s = summary(rows)
    if args.json:
        print(json.dumps({"out": str(out), "report": str(report), **_jsonable(s)}, indent=2))
    else:
        print(_text(s, report))
    return 1 if s["toppled"] or s["errors"] else 0


def _jsonable(value):
    """The summary with fault tallies as a list and non-finite numbers as null."""
    if isinstance(value, dict):
        if value and all(isinstance(k, tuple) for k in value):
            return [{"fault": k, "outcome": o, "trials": n} for (k, o), n in sorted(value.items())]
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _text(s: dict, report: Path) -> str:
    def pct(x: float) -> str:
        return f"{100 * x:.2f} %" if math.isfinite(x) else "n/a"

    lines = [
        f"{s['trials']} trials: {s['toppled']} toppled, {s['accepted']} accepted, "
        f"{s['refused_before_motion']} refused before motion, {s['refused_during_run']} "
        f"refused during the run, {s['errors']} errors",
        f"accepted |error| median / p95 / max: mass {pct(s['error_median']['mass'])} / "
        f"{pct(s['error_p95']['mass'])} / {pct(s['error_max']['mass'])}, z_c "
        f"{pct(s['error_median']['z_c'])} / {pct(s['error_p95']['z_c'])} / "
        f"{pct(s['error_max']['z_c'])}",
        f"smallest margin to theta*: {s['smallest_margin_deg']:.2f} deg",
        f"report: {report}",
    ]
    return "\n".join(lines)
