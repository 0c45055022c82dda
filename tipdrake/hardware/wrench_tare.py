"""Tare (zero) a force/torque reading before contact, the way the simulated sensor does.

While the tare signal is held the sensor averages its raw readings into an offset; when it
is released the offset freezes and the output is raw - offset. The tool's weight and the
sensor's own bias vanish that way, and nothing during the push can move the zero. Pure numpy;
the state is three arrays so a Drake system can keep it in its discrete state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TareState:
    offset: np.ndarray  # (6,) subtracted from every reading
    total: np.ndarray  # (6,) sum of the readings of the current tare window
    count: int  # readings in the current tare window (0 = not taring)


def initial_tare_state() -> TareState:
    return TareState(offset=np.zeros(6), total=np.zeros(6), count=0)


def update_tare(state: TareState, raw: np.ndarray | None, taring: bool) -> TareState:
    """Advance the tare by one sample. `raw` is a fresh reading or None (nothing new).

    Not taring ends the window and keeps the offset; taring folds each fresh reading into
    the average of the current window (a new window restarts it)."""
    if not taring:
        return TareState(state.offset, np.zeros(6), 0)
    if raw is None:
        return state
    total = state.total + raw
    count = state.count + 1
    return TareState(offset=total / count, total=total, count=count)
