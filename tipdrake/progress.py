"""One updating progress line on stderr for long runs (simulate, run)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable


def progress_line(label: str) -> Callable[[float, str], None]:
    """A callback(t, phase) printing "label: t = ... phase (wall ...)" in place."""
    start = time.perf_counter()

    def show(t: float, phase: str) -> None:
        wall = time.perf_counter() - start
        print(
            f"\r{label}: t = {t:5.1f} s  {phase:<13} (wall {wall:5.1f} s)",
            end="",
            file=sys.stderr,
            flush=True,
        )

    return show
