"""The tag's latency, found from the data when the log does not carry it (pure numpy).

A camera frame reaches the log some time after it was captured (readout, transfer,
detection): 85-130 ms on a real rig, and a log without `tilt_age` does not say how much.
The contact kinematics do not lag: while the ball stays on the face, the tilt is a known
function of where the fingertip is (tipdrake.estimation.tilt). So the latency is the time
shift that best aligns the tag frames with the kinematic tilt. The push (tilt rising) and
the retract (tilt falling) shift opposite ways under a wrong latency, which tells a latency
apart from a constant offset of the tag; the kinematics' constants (the standoff c, the
compliance k and the arm's yield a), the tag's residual zero and its scale are fitted along
with it, linearised about their priors, so that they cannot be mistaken for it either: an
arm that yields puts the kinematics ahead of the ball by a share of the push force, which
rises and falls with the tilt as a latency does.

The search is a coarse grid over [0, max_latency_s], a fine one around its best, and a
parabola through the fine grid's best three points: each point is one interpolation and a
small solve per model (with and without the arm's yield and the tag's scale), each pass
over its lags in one batch, where a nonlinear solver's per-call overhead would cost more
than the search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipdrake.estimation.tilt import TAG_SCALE_SD

MAX_LATENCY_S = 0.25  # s: a longer latency than any camera pipeline on a real rig shows
COARSE_STEP_S = 0.02  # s, the first pass over [0, MAX_LATENCY_S]
FINE_STEP_S = 0.002  # s, the second, around the first's best
TERM_CHI2 = 3.84  # chi-square, 1 degree of freedom, p = 0.05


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
    push_grid: np.ndarray | None = None,
    arm_prior: tuple[float, float] = (0.0, 1e-3),
    tag_noise: float = float(np.deg2rad(0.2)),
) -> LatencyEstimate | None:
    """The latency that best aligns the tipping frames (times as logged, tilts zeroed at
    rest) with the kinematic tilt on the estimator's grid; None when the frames cannot
    tell (too few, or no change of tipping direction to separate a latency from an
    offset). `push_grid`, the force along the push, lets the arm's yield a be fitted, with
    `arm_prior` (mean, SD in m/N) on it, and the tag's scale has the kinematic fit's prior
    (tilt.TAG_SCALE_SD), both weighed against `tag_noise` (rad, a frame's SD): free, the
    yield, the scale and the latency trade against each other on a noisy tag, all three
    moving the kinematics against the tag while the force is high."""
    if len(t_frames) < 20:
        return None
    theta_kin, d_standoff = kinematic_tilt(x_grid, z_grid, n_grid, standoff, compliance)
    d_compliance = -d_standoff * n_grid
    curves = [theta_kin, d_standoff, d_compliance]
    if push_grid is not None:
        # d theta / d a: the ball is behind the logged fingertip by a x the push force.
        rho = np.hypot(x_grid, z_grid)
        u = np.clip(standoff - compliance * n_grid, -0.999 * rho, 0.999 * rho)
        per_x = (z_grid - u * x_grid * d_standoff) / rho**2
        curves.append(np.where(d_standoff > 0, -push_grid * per_x, 0.0))
    rate = np.gradient(theta_kin, t_grid)
    lo, hi = t_grid[0], t_grid[-1]
    # Only frames whose capture time stays inside the grid for every latency tried.
    keep = (t_frames - max_latency_s >= lo) & (t_frames <= hi)
    tf, y = t_frames[keep], theta_frames[keep]
    rising = np.interp(tf, t_grid, rate)
    if len(tf) < 20 or not (np.any(rising > 0) and np.any(rising < 0)):
        return None
    curves = np.stack(curves)
    priors = {"arm": (arm_prior[0], (tag_noise / arm_prior[1]) ** 2)}
    priors["scale"] = (0.0, (tag_noise / TAG_SCALE_SD) ** 2)
    terms = [(), ("scale",)] + ([("arm",), ("arm", "scale")] if push_grid is not None else [])
    models = _Models.of(terms, priors, len(curves) + 1)  # design: the curves and the zero
    # Every lag tried is evaluated once for all models, and each pass of the search in one
    # batch (one interpolation and one stacked solve for all its lags and models): the
    # coarse grid, then every model's fine grid around its best (they mostly share their
    # lags), then each model's parabola vertex. numpy's per-call overhead, not arithmetic,
    # is what a lag-by-lag loop would spend.
    cache: dict[int, np.ndarray] = {}

    def evaluate(lags: np.ndarray) -> np.ndarray:
        """(L, M) rss of each model at each lag."""
        keys = [round(lag * 1e9) for lag in lags]
        todo = sorted({k for k in keys if k not in cache})
        if todo:
            rss = _misfits(tf[None, :] - np.array(todo)[:, None] * 1e-9, y, t_grid, curves, models)
            cache.update(zip(todo, rss, strict=True))
        return np.array([cache[k] for k in keys])

    dof = len(tf) - models.mask.sum(axis=1)
    coarse = np.arange(0.0, max_latency_s + 0.5 * COARSE_STEP_S, COARSE_STEP_S)
    table = evaluate(coarse)
    half = round(0.5 * COARSE_STEP_S / FINE_STEP_S)  # the fine grid spans the coarse step
    grids = []
    for k in range(len(terms)):
        lags = coarse[int(np.argmin(table[:, k]))] + FINE_STEP_S * np.arange(-half, half + 1)
        grids.append(lags[(lags >= 0.0) & (lags <= max_latency_s)])
    evaluate(np.concatenate(grids))
    vertices = [_vertex(grid, evaluate(grid)[:, k]) for k, grid in enumerate(grids)]
    best = evaluate(np.array([lag for lag, _ in vertices]))
    fits = []
    for k, (lag, curvature) in enumerate(vertices):
        rss = float(best[k, k])
        # rss(L) ~ rss_min + s^2 (L - L0)^2 / se^2, with s^2 the residual variance.
        s2 = rss / max(int(dof[k]), 1)
        se = float(np.sqrt(2.0 * s2 / curvature)) if curvature > 0 else float("inf")
        fits.append((lag, se, rss, int(dof[k])))
    # A term costs the latency precision where the tag has nothing for it to correct: each
    # is kept when it explains what chance would not (a chi-square of one degree of freedom
    # at p = 0.05, in units of the fullest model's residual variance).
    s2 = fits[-1][2] / max(fits[-1][3], 1)
    cost = [fit[2] + TERM_CHI2 * s2 * n for fit, n in zip(fits, models.terms, strict=True)]
    k = int(np.argmin(cost))
    lag, se = fits[k][:2]
    return LatencyEstimate(float(lag), se, int(len(tf)))


def _vertex(lags: np.ndarray, rss: np.ndarray) -> tuple[float, float]:
    """(lag, curvature) of a fine grid's misfit: its best lag moved to the vertex of the
    parabola through its best three points; curvature NaN at the grid's edge."""
    i = int(np.argmin(rss))
    lag, curvature = float(lags[i]), float("nan")
    if 0 < i < len(lags) - 1:
        r0, r1, r2 = rss[i - 1 : i + 2]
        curvature = (r0 - 2.0 * r1 + r2) / FINE_STEP_S**2
        if curvature > 0:
            lag = float(lags[i] + 0.5 * FINE_STEP_S * (r0 - r2) / (r0 - 2.0 * r1 + r2))
    return lag, float(curvature)


@dataclass(frozen=True)
class _Models:
    """Linear models of the tag's misfit, stacked: which columns of the design [standoff,
    compliance, zero, scale, arm] each fits (`mask`), the ridges (mean, weight) on them, and
    how many optional terms (scale, arm) each adds."""

    mask: np.ndarray  # (M, K) bool
    mean: np.ndarray  # (M, K)
    weight: np.ndarray  # (M, K)
    terms: np.ndarray  # (M,) int

    @classmethod
    def of(
        cls, terms: list[tuple[str, ...]], priors: dict[str, tuple[float, float]], k: int
    ) -> _Models:
        column = {"scale": 3, "arm": 4}
        mask = np.zeros((len(terms), k), bool)
        mean, weight = np.zeros((len(terms), k)), np.zeros((len(terms), k))
        mask[:, :3] = True
        for i, names in enumerate(terms):
            for name in names:
                mask[i, column[name]] = True
                mean[i, column[name]], weight[i, column[name]] = priors[name]
        return cls(mask, mean, weight, np.array([len(t) for t in terms]))


def _misfits(
    t_capture: np.ndarray,
    y: np.ndarray,
    t_grid: np.ndarray,
    curves: np.ndarray,
    models: _Models,
) -> np.ndarray:
    """(L, M) residual sums of squares of the tag against the kinematic tilt, per row of
    capture times (L, F: one per lag tried) and per model: the standoff, compliance and
    zero corrections fitted by linear least squares, with the models' optional terms, the
    tag's scale and the arm's yield (the curves' last row). A tag that reads the tilt a few
    per cent low, as through a camera off the pivot axis, would otherwise pass for a longer
    latency: it too puts the tag below the kinematics while the tilt rises.
    curves: (K, G) kinematic tilt and its derivatives by its constants on the grid,
    interpolated together and solved by normal equations, with each model's ridges, whose
    penalty counts in its rss."""
    j = np.clip(np.searchsorted(t_grid, t_capture), 1, len(t_grid) - 1)
    t0 = t_grid[j - 1]
    w = (t_capture - t0) / (t_grid[j] - t0)
    v = curves[:, j - 1]  # (K, L, F)
    v += (curves[:, j] - v) * w
    r = y - v[0]  # (L, F)
    # One Gram matrix per lag serves all models, each solving its own sub-block: stacked,
    # the absent columns an identity block, in one batched solve.
    A = np.concatenate([v[1:3], np.ones_like(w)[None], v[0:1], v[3:]])  # (C, L, F)
    G = np.einsum("clf,dlf->lcd", A, A)
    b = np.einsum("clf,lf->lc", A, r)
    rr = np.einsum("lf,lf->l", r, r)
    mask = models.mask  # (M, C)
    pair = mask[:, :, None] & mask[:, None, :]
    Gm = np.where(pair[None], G[:, None], 0.0)  # (L, M, C, C)
    ridge = np.where(mask, models.weight + 1e-12, 1.0)
    bm = np.where(mask[None], b[:, None], 0.0)  # (L, M, C)
    lhs = Gm + ridge[:, :, None] * np.eye(b.shape[1])
    x = np.linalg.solve(lhs, (bm + models.weight * models.mean)[..., None])[..., 0]
    # |r - A x|^2 from the Gram matrix, plus the ridges' penalty.
    dx = np.where(mask, x - models.mean, 0.0)
    return (
        rr[:, None]
        - 2.0 * np.einsum("lmk,lmk->lm", x, bm)
        + np.einsum("lmk,lmkc,lmc->lm", x, Gm, x)
        + np.einsum("mk,lmk->lm", models.weight, dx * dx)
    )
