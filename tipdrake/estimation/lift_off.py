"""Where the object really tips about its edge: the lowest tilt the rigid-edge model holds
from (pure numpy).

Until the base has lifted clear, the table still bears inside the pivot edge (a compliant
or rounded base): the reaction's moment about the pivot line makes the measured torque fall
below the model's line a cos(theta) - b sin(theta), and a fit that starts there bends its
slope, the CoM height. On a real rig this lasts to 2-2.5 deg. So each phase is fitted on
the upper half of its tilt range, where the base is clear, and the residuals of the lower
tilts are averaged in bins: the highest bin whose torque lies significantly below the line
marks the end of lift-off, and the fit starts above it. Significance is judged against
the upper fit's own residual noise, with the samples' autocorrelation counted, so noise
alone rarely moves the cut.
"""

from __future__ import annotations

import numpy as np

from tipdrake.estimation.fit import autocorrelation_time
from tipdrake.estimation.segmentation import robust_sd

BIN = np.deg2rad(0.25)  # rad, width of a tilt bin
SIGNIFICANCE = 4.0  # SEs below the line that mark a bin as still lifting off
MIN_BIN_SAMPLES = 5


def lift_off_tilt(
    theta: np.ndarray, tau: np.ndarray, windows: list[tuple[int, int]], floor: float
) -> float:
    """The tilt (rad) from which the torque follows the rigid-edge model in every phase of
    `windows` (index ranges of the tipping samples), never below `floor`."""
    cut = floor
    for a, b in windows:
        th, tq = theta[a:b], tau[a:b]
        if len(th) < 4 * MIN_BIN_SAMPLES:
            continue
        top = float(np.max(th))
        upper = th >= max(floor, 0.5 * top)
        low = (th >= floor) & ~upper
        if upper.sum() < 2 * MIN_BIN_SAMPLES or low.sum() < MIN_BIN_SAMPLES:
            continue
        A = np.column_stack([np.cos(th), -np.sin(th)])
        coef, *_ = np.linalg.lstsq(A[upper], tq[upper], rcond=None)
        resid = tq - A @ coef
        sd = robust_sd(resid[upper])
        tau_int = autocorrelation_time(resid[upper])
        edges = np.arange(floor, max(floor, 0.5 * top) + BIN, BIN)
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            in_bin = low & (th >= lo) & (th < hi)
            n = int(in_bin.sum())
            if n < MIN_BIN_SAMPLES:
                continue
            se = sd * np.sqrt(tau_int / n)
            if float(np.mean(resid[in_bin])) < -SIGNIFICANCE * se:
                cut = max(cut, float(hi))
    return cut
