"""The `tipdrake` console script.

Each subcommand lives in its own module under tipdrake.commands and exposes
`register(subparsers)`; heavy imports (Drake, OpenCV) happen inside the handlers so that
`tipdrake --help` and `tipdrake estimate` start fast. Every handler returns an exit code;
user errors are raised as `UsageError` and printed as one line (exit code 2, no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

from tipdrake.errors import Terminated, UsageError

# Order is the order shown in `tipdrake --help`.
_COMMAND_MODULES = (
    "simulate",
    "estimate",
    "probe",
    "reproduce",
    "campaign",
    "run",
    "egm_sim",
    "calibrate_camera",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tipdrake",
        description="Estimate an object's CoM height, mass and toppling angle from one "
        "sub-critical push-retract tipping experiment.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(f"tipdrake.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"tipdrake.commands.{name}":
                continue  # that command is not part of this build
            raise
        module.register(subparsers)
    return parser


# Options whose values may start with "-" (face lists such as -y,+y,-x): argparse would
# take such a value for an option, so "--faces -y,+y" is joined into "--faces=-y,+y".
_DASH_VALUED = ("--faces",)


def _join_dash_values(argv: list[str]) -> list[str]:
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in _DASH_VALUED:
            value = next(it, None)
            out.append(arg if value is None else f"{arg}={value}")
        else:
            out.append(arg)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_dash_values(sys.argv[1:] if argv is None else argv))
    # Only the main thread may set a handler; a thread running a command (the hardware
    # tests run egm-sim so) leaves SIGTERM to whoever owns the process.
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main else None
    try:
        return int(args.handler(args) or 0)
    except UsageError as e:
        print(f"tipdrake {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"tipdrake {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"tipdrake {args.command}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"tipdrake {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        if in_main:  # None: the handler before was not Python's, and the default is restored
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _raise_terminated(signum: int, frame) -> None:
    raise Terminated


if __name__ == "__main__":
    sys.exit(main())
