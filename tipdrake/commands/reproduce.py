"""`tipdrake reproduce [--quick] [--out DIR] [--jobs N]`: the paper's sweep in simulation.

Runs 4 objects x eta {0.1, 0.5, 0.65} (x seeds, x MPC and constant-speed controllers) as
`tipdrake simulate` runs each, in parallel processes, and writes DIR/results.csv,
DIR/report.md (the paper's tables with our numbers beside theirs) and the figures.
--quick is one seed, MPC everywhere plus the constant-speed comparison on the box.
Exit code 0 when every run finished (refusals are results, not failures), 1 when some run
raised an error, 2 on bad input.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from tipdrake.errors import UsageError

DEFAULT_OUT = "reproduce_out"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "reproduce",
        help="run the paper's object x eta sweep in simulation; write tables and figures",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="one seed, MPC for the sweep + MPC vs constant on the box (under 10 min on 2 cores)",
    )
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help="output directory")
    p.add_argument("--jobs", metavar="N", type=int, help="worker processes (default: all CPUs)")
    p.add_argument("--seeds", metavar="N", type=int, help="seeds per run (default 1 quick, 3 full)")
    p.add_argument(
        "--objects",
        metavar="LIST",
        help="comma-separated subset of box,heart,flashlight,monitor (default: all)",
    )
    p.add_argument("--etas", metavar="LIST", help="comma-separated safety margins (default: paper)")
    p.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help='a local process pool (default) or Ray (pip install -e ".[ray]")',
    )
    p.add_argument(
        "--address", help="Ray cluster address (auto or HOST:PORT; default: a local instance)"
    )
    p.set_defaults(handler=run)


def _objects(text: str | None) -> tuple[str, ...]:
    from tipdrake import paper

    if text is None:
        return paper.OBJECTS
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in paper.OBJECTS]
    if unknown or not names:
        raise UsageError(
            f"--objects {text}: unknown object(s) {', '.join(unknown) or '(none given)'}; "
            f"choose from {','.join(paper.OBJECTS)}"
        )
    return names


def _etas(text: str | None) -> tuple[float, ...]:
    from tipdrake import paper

    if text is None:
        return paper.ETAS
    from tipdrake.eta import validate_eta

    values = [v for v in text.split(",") if v.strip()]
    if not values:
        raise UsageError(f"--etas {text!r}: expected comma-separated numbers")
    try:
        return tuple(validate_eta(v.strip(), f"--etas {text}: eta") for v in values)
    except ValueError as e:
        raise UsageError(str(e)) from None


def run(args: argparse.Namespace) -> int:
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs {args.jobs}: need at least 1")
    if args.seeds is not None and args.seeds < 1:
        raise UsageError(f"--seeds {args.seeds}: need at least 1")
    objects, etas = _objects(args.objects), _etas(args.etas)
    if args.address and args.engine != "ray":
        raise UsageError("--address is for --engine ray")
    if args.engine == "ray":
        from tipdrake.ray_tasks import require_ray

        require_ray()  # before the output directory is made

    from tipdrake.reproduce.pipeline import reproduce
    from tipdrake.reproduce.report import RESULTS_CSV
    from tipdrake.reproduce.results import read_results

    command = "tipdrake " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = reproduce(
        args.out,
        quick=args.quick,
        jobs=args.jobs,
        seeds=args.seeds,
        objects=objects,
        etas=etas,
        command=command if sys.argv[1:2] == ["reproduce"] else "",
        engine=args.engine,
        address=args.address,
    )
    rows = read_results(report.parent / RESULTS_CSV)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    summary = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
    print(f"{len(rows)} runs ({summary})")
    print(f"results: {report.parent / RESULTS_CSV}")
    print(f"report:  {report}")
    return 1 if counts.get("error") else 0
