"""The tag's latency, found from the data when the log does not carry it (pure numpy).

A camera frame reaches the log some time after it was captured (readout, transfer,
detection): 85-130 ms on a real rig, and a log without `tilt_age` does not say how much.
The contact kinematics do not lag: while the ball stays on the face, the tilt is a known
function of where the fingertip is (tipdrake.estimation.tilt). So the latency is the time
shift that best aligns the tag frames with the kinematic tilt. The push (tilt rising) and
the retract (tilt falling) shift opposite ways under a wrong latency, which tells a latency
apart from a constant offset of the tag; the kinematics' two constants (the standoff c and
the compliance k), the tag's residual zero and its scale are fitted along with it,
linearised about their priors, so that they cannot be mistaken for it either.

The search is a coarse grid over [0, max_latency_s], a fine one around its best, and a
parabola through the fine grid's best three points: each point is one interpolation and a
3x3 solve, where a nonlinear solver's per-call overhead would cost more than the search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_LATENCY_S = 0.25  # s: a longer latency than any camera pipeline on a real rig shows
COARSE_STEP_S = 0.01  # s, the first pass over [0, MAX_LATENCY_S]
FINE_STEP_S = 0.002  # s, the second, around the first's best
SCALE_CHI2 = 3.84  # chi-square, 1 degree of freedom, p = 0.05


@dataclass(frozen=True)
class LatencyEstimate:
    latency_s: float  # s, how much later a frame is logged than it was captured
    se_s: float  # s, its standard error (from the curvature of the misfit)
    frames: int  # tag frames used


def kinematic_tilt(
    x: np.ndarray, z: np.ndarray, n: np.ndarray, standoff: float, compliance: float
) -> tuple[np.ndarray, np.ndarray]:
    """The tilt of a planar face touched by the ball centre at (x, z) in {O} under contact
    force n, and its derivative with respect to the standoff (see tipdrake.estimation.tilt)."""
    rho = np.hypot(x, z)
    u = np.clip(standoff - compliance * n, -0.999 * rho, 0.999 * rho)
    theta = np.arctan2(x, z) + np.arcsin(u / rho)
    # Out of contact, or before the face has lifted, the object rests: no tilt, and the
    # constants do not move it.
    lifted = (n > 0) & (theta > 0)
    return np.where(lifted, theta, 0.0), np.where(lifted, 1.0 / np.sqrt(rho**2 - u**2), 0.0)


def calibrate_latency(
    t_frames: np.ndarray,
    theta_frames: np.ndarray,
    t_grid: np.ndarray,
    x_grid: np.ndarray,
    z_grid: np.ndarray,
    n_grid: np.ndarray,
    standoff: float,
    compliance: float,
    max_latency_s: float = MAX_LATENCY_S,
) -> LatencyEstimate | None:
    """The latency that best aligns the tipping frames (times as logged, tilts zeroed at
    rest) with the kinematic tilt on the estimator's grid; None when the frames cannot
    tell (too few, or no change of tipping direction to separate a latency from an
    offset)."""
    if len(t_frames) < 20:
        return None
    theta_kin, d_standoff = kinematic_tilt(x_grid, z_grid, n_grid, standoff, compliance)
    d_compliance = -d_standoff * n_grid
    rate = np.gradient(theta_kin, t_grid)
    lo, hi = t_grid[0], t_grid[-1]
    # Only frames whose capture time stays inside the grid for every latency tried.
    keep = (t_frames - max_latency_s >= lo) & (t_frames <= hi)
    tf, y = t_frames[keep], theta_frames[keep]
    rising = np.interp(tf, t_grid, rate)
    if len(tf) < 20 or not (np.any(rising > 0) and np.any(rising < 0)):
        return None
    curves = np.stack([theta_kin, d_standoff, d_compliance])
    # One coarse pass serves both models (one interpolation per lag, two solves); each then
    # gets its own fine search around its best.
    coarse = np.arange(0.0, max_latency_s + 0.5 * COARSE_STEP_S, COARSE_STEP_S)
    table = np.array([_misfit(tf - lag, y, t_grid, curves)[:2] for lag in coarse])
    (lag, se, rss, _), (lag_s, se_s, rss_s, dof_s) = (
        _refine(tf, y, t_grid, curves, coarse[int(np.argmin(table[:, k]))], max_latency_s, k)
        for k in (0, 1)
    )
    # The scale costs the latency precision where the tag has none to correct: it is kept
    # when it explains what chance would not (a chi-square of one degree of freedom at
    # p = 0.05; rss is in units of the residual variance there).
    if rss - rss_s > SCALE_CHI2 * rss_s / max(dof_s, 1):
        lag, se = lag_s, se_s
    return LatencyEstimate(float(lag), se, int(len(tf)))


def _refine(
    tf: np.ndarray,
    y: np.ndarray,
    t_grid: np.ndarray,
    curves: np.ndarray,
    best: float,
    max_latency_s: float,
    model: int,
) -> tuple[float, float, float, int]:
    """(latency, its SE, rss, dof) of a fine grid around `best` and a parabola through its
    best three points, for `model` 0 (without the tag's scale) or 1 (with it)."""

    def misfit(lag: float) -> tuple[float, int]:
        rss = _misfit(tf - lag, y, t_grid, curves)
        return rss[model], rss[2] - model

    lags = best + FINE_STEP_S * np.arange(-5, 6)
    lags = lags[(lags >= 0.0) & (lags <= max_latency_s)]
    rss = np.array([misfit(lag)[0] for lag in lags])
    i = int(np.argmin(rss))
    lag, curvature = lags[i], np.nan
    if 0 < i < len(lags) - 1:
        r0, r1, r2 = rss[i - 1 : i + 2]
        curvature = (r0 - 2.0 * r1 + r2) / FINE_STEP_S**2
        if curvature > 0:
            lag = lags[i] + 0.5 * FINE_STEP_S * (r0 - r2) / (r0 - 2.0 * r1 + r2)
    rss_best, dof = misfit(lag)
    # rss(L) ~ rss_min + s^2 (L - L0)^2 / se^2, with s^2 the residual variance.
    s2 = rss_best / max(dof, 1)
    se = float(np.sqrt(2.0 * s2 / curvature)) if curvature > 0 else float("inf")
    return float(lag), se, rss_best, dof


def _misfit(
    t_capture: np.ndarray, y: np.ndarray, t_grid: np.ndarray, curves: np.ndarray
) -> tuple[float, float, int]:
    """Residual sums of squares of the tag against the kinematic tilt at the capture times,
    with the standoff, compliance and zero corrections fitted by linear least squares:
    (without, with the tag's scale fitted too, the degrees of freedom without it). A tag
    that reads the tilt a few per cent low, as through a camera off the pivot axis, would
    otherwise pass for a longer latency: it too puts the tag below the kinematics while the
    tilt rises.
    curves: (3, G) kinematic tilt and its standoff and compliance derivatives on the grid,
    interpolated together (one search for the three) and solved by normal equations."""
    j = np.clip(np.searchsorted(t_grid, t_capture), 1, len(t_grid) - 1)
    t0, t1 = t_grid[j - 1], t_grid[j]
    w = (t_capture - t0) / (t1 - t0)
    kin, d_standoff, d_compliance = curves[:, j - 1] * (1.0 - w) + curves[:, j] * w
    r = y - kin
    out = []
    for A in (
        np.column_stack([d_standoff, d_compliance, np.ones_like(kin)]),
        np.column_stack([d_standoff, d_compliance, np.ones_like(kin), kin]),
    ):
        AtA = A.T @ A + 1e-12 * np.eye(A.shape[1])
        resid = r - A @ np.linalg.solve(AtA, A.T @ r)
        out.append(float(resid @ resid))
    return out[0], out[1], len(r) - 4
