"""Fit (m, z_c) -- and the finger-friction lever -- to torque-tilt data of one trial.

Model (the pivot-axis component of the 3-D torque balance, with the measured torque taken
about the logged fingertip point):
    tau = m g (d cos(theta) - z_c sin(theta)) + r f
where f is the measured force along the face (finger friction) and r the lever between the
logged point and the true contact (a ball fingertip's radius). Within one phase f is
proportional to the push force, so r cannot be told apart from (m, z_c) and a single-phase
fit (r = 0) is biased; friction flips sign between push and retract, so a joint fit
identifies r and removes the bias.

Where the push speed changes, the object's inertia about the pivot adds I theta''. I is
either a free parameter or, when the tool's inertia has been taken out of the force
(FitData.inertia_ratio), tied to the mass and CoM a rigid body has: I = (1 + ratio) m
(d^2 + z_c^2), its CoM's m (d^2 + z_c^2) plus its own inertia about the CoM. A free I trades
off against z_c under force noise (measured, MPC trials: twice the scatter of z_c).

Steps: a linear least-squares warm start (the model is linear in m d, m z_c, r), outliers
rejected by the median absolute deviation of its residuals, then scipy's bounded nonlinear
least squares with a robust loss on (m, z_c, r). The covariance comes from the Jacobian,
inflated by the residuals' autocorrelation time (filtered samples are not independent) and
widened by known systematic uncertainties (force baseline, tilt standoff) propagated
through the same linearisation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from tipdrake.estimation.segmentation import median, robust_sd

Z95 = 1.959964


@dataclass
class FitData:
    theta: np.ndarray  # (n,) rad
    tau: np.ndarray  # (n,) N m, measured torque about the pivot axis
    f_t: np.ndarray  # (n,) N, measured force along the face
    systematic: list[tuple[np.ndarray, float, float]] = field(default_factory=list)
    # each: (d tau_measured / d error, per sample), the standard error of that error source,
    # and d d / d error: a source that moves the CoM's distance d from the pivot (a prior)
    # also rescales the fit's (m, z_c) = (a / (g d), b / a d) at fixed data.
    theta_ddot: np.ndarray | None = None  # (n,) rad/s^2: fit the inertia term I theta''
    # I = (1 + ratio) m (d^2 + z_c^2) instead of a free I; its standard error joins the CI.
    inertia_ratio: float | None = None
    inertia_ratio_se: float = 0.0

    def subset(self, mask: np.ndarray) -> FitData:
        return FitData(
            self.theta[mask],
            self.tau[mask],
            self.f_t[mask],
            [(s[mask], se, dd) for s, se, dd in self.systematic],
            None if self.theta_ddot is None else self.theta_ddot[mask],
            self.inertia_ratio,
            self.inertia_ratio_se,
        )

    @property
    def tied_inertia(self) -> bool:
        return self.theta_ddot is not None and self.inertia_ratio is not None


@dataclass
class FitResult:
    mass: float
    z_c: float
    theta_star: float
    friction_arm: float  # m (0 and fixed when the fit has no friction term)
    inertia: float  # kg m^2 about the pivot (0 and fixed without the inertia term)
    cov: np.ndarray  # (2, 2) covariance of (m, z_c)
    # (2, 2) the same at the declared d: the uncertainty of d moves m and z_c but not the
    # moments m d and m z_c, which Estimate.moments takes from this one.
    cov_fixed_d: np.ndarray
    n: int
    n_eff: float
    residual_sd: float  # N m
    inliers: np.ndarray  # bool mask over the fitted samples
    d: float

    @property
    def mass_ci95(self) -> tuple[float, float]:
        s = float(np.sqrt(self.cov[0, 0]))
        return self.mass - Z95 * s, self.mass + Z95 * s

    @property
    def z_c_ci95(self) -> tuple[float, float]:
        s = float(np.sqrt(self.cov[1, 1]))
        return self.z_c - Z95 * s, self.z_c + Z95 * s

    @property
    def theta_star_ci95(self) -> tuple[float, float]:
        """theta* decreases with z_c: map the z_c interval's ends."""
        lo, hi = self.z_c_ci95
        return float(np.arctan2(self.d, hi)), float(np.arctan2(self.d, max(lo, 1e-9)))


# Extra linear terms of the model and their bounds: finger friction's lever (m), and the
# object's inertia about the pivot (kg m^2), for pushes whose speed changes (the MPC brakes
# where the torque is smallest, so I theta'' is a few per cent of it there).
_FRICTION_BOUNDS = (-0.1, 0.1)
_INERTIA_BOUNDS = (0.0, 10.0)


def _extras(
    data: FitData, with_friction: bool, linear: bool = False
) -> tuple[list[np.ndarray], list[tuple]]:
    """The extra columns and their bounds: friction, and a free inertia (always in the
    linear warm start, where a tied one cannot be expressed)."""
    cols, bounds = [], []
    if with_friction:
        cols.append(data.f_t)
        bounds.append(_FRICTION_BOUNDS)
    if data.theta_ddot is not None and (linear or not data.tied_inertia):
        cols.append(data.theta_ddot)
        bounds.append(_INERTIA_BOUNDS)
    return cols, bounds


def _design(data: FitData, with_friction: bool) -> np.ndarray:
    extras, _ = _extras(data, with_friction, linear=True)
    return np.column_stack([np.cos(data.theta), -np.sin(data.theta), *extras])


def _inertia(data: FitData, x: np.ndarray, d: float) -> float:
    if data.tied_inertia:
        return float((1.0 + data.inertia_ratio) * x[0] * (d * d + x[1] ** 2))
    return float(x[-1]) if data.theta_ddot is not None else 0.0


def autocorrelation_time(resid: np.ndarray, max_lag: int = 50) -> float:
    """Integrated autocorrelation time 1 + 2 sum(rho_k), summed while rho_k stays above 0.05
    (filtered, decimated samples are not independent: this is how many samples one
    independent sample is worth)."""
    r = resid - resid.mean()
    var = float(r @ r)
    lags = min(max_lag, len(r) // 4)
    if var <= 0 or lags < 1:
        return 1.0
    n = len(r)
    rho = np.correlate(r, r, mode="full")[n : n + lags - 1] / var  # lags 1 .. lags-1
    below = np.flatnonzero(rho <= 0.05)
    keep = rho[: below[0]] if len(below) else rho
    return float(1.0 + 2.0 * keep.sum())


@dataclass
class _Problem:
    """One model fit inside the stacked least-squares problem."""

    data: FitData
    with_friction: bool
    extras: list[np.ndarray]  # extra linear columns over the inliers (friction, inertia)
    extra_bounds: list[tuple]
    x0: np.ndarray
    inliers: np.ndarray
    cols: slice  # its parameters' columns in the stacked vector
    rows: slice  # its residuals' rows


def _warm_start(data: FitData, d: float, g: float, with_friction: bool):
    """Linear least squares on (m g d, m g z_c, extras); MAD outlier rejection; refit."""
    A = _design(data, with_friction)
    n_par = A.shape[1]
    if len(data.tau) < n_par + 5:
        raise ValueError(f"only {len(data.tau)} samples to fit")
    coef, *_ = np.linalg.lstsq(A, data.tau, rcond=None)
    resid = data.tau - A @ coef
    scale = max(robust_sd(resid), 1e-9 * max(1e-9, float(np.abs(data.tau).max())))
    inliers = np.abs(resid - median(resid)) < 3.5 * scale
    if inliers.sum() < n_par + 5:
        inliers[:] = True
    coef, *_ = np.linalg.lstsq(A[inliers], data.tau[inliers], rcond=None)
    m0 = max(float(coef[0]) / (g * d), 1e-4)
    zc0 = float(np.clip(float(coef[1]) / (m0 * g), 1e-4, 5.0))
    _, bounds = _extras(data, with_friction, linear=True)
    extra0 = [
        float(np.clip(c, lo + 1e-9, hi - 1e-9))
        for c, (lo, hi) in zip(coef[2:], bounds, strict=True)
    ]
    if data.tied_inertia:
        extra0 = extra0[:-1]  # the non-linear fit ties it to (m, z_c)
    return np.array([m0, zc0, *extra0]), inliers, scale


def linear_estimate(data: FitData, d: float, g: float) -> np.ndarray:
    """(m, z_c) of the warm start alone (with friction and, if given, inertia terms)."""
    x0, _, _ = _warm_start(data, d, g, with_friction=True)
    return x0[:2]


def fit_models(datasets: list[tuple[FitData, bool]], d: float, g: float) -> list[FitResult]:
    """Fit several (data, with_friction) models -- push, retract, combined -- at once.

    The models share no parameters, so stacking them into one bounded robust least-squares
    problem (block-diagonal Jacobian) gives each the solution it would get alone, with
    scipy's per-call overhead paid once instead of three times.
    """
    problems: list[_Problem] = []
    col = row = 0
    scales = []
    for data, with_friction in datasets:
        x0, inliers, scale = _warm_start(data, d, g, with_friction)
        n_par, n_res = len(x0), int(inliers.sum())
        extras, bounds = _extras(data, with_friction)
        problems.append(
            _Problem(
                data,
                with_friction,
                [e[inliers] for e in extras],
                bounds,
                x0,
                inliers,
                slice(col, col + n_par),
                slice(row, row + n_res),
            )
        )
        scales.append(scale)
        col, row = col + n_par, row + n_res
    arrays = [
        (
            np.cos(p.data.theta[p.inliers]),
            np.sin(p.data.theta[p.inliers]),
            p.data.tau[p.inliers],
            p.data.theta_ddot[p.inliers] * (1.0 + p.data.inertia_ratio)
            if p.data.tied_inertia
            else None,
        )
        for p in problems
    ]
    d2 = d * d
    # Residuals in units of each model's noise scale, so one robust f_scale serves all.
    weights = [1.0 / s for s in scales]

    def residuals(x):
        out = np.empty(row)
        for p, (c, s, tau, tdd), w in zip(problems, arrays, weights, strict=True):
            xp = x[p.cols]
            r = xp[0] * g * (d * c - xp[1] * s) - tau
            if tdd is not None:
                r = r + xp[0] * (d2 + xp[1] ** 2) * tdd
            for k, e in enumerate(p.extras):
                r = r + xp[2 + k] * e
            out[p.rows] = w * r
        return out

    def jacobian(x):
        J = np.zeros((row, col))
        for p, (c, s, _, tdd), w in zip(problems, arrays, weights, strict=True):
            xp = x[p.cols]
            J[p.rows, p.cols.start] = w * g * (d * c - xp[1] * s)
            J[p.rows, p.cols.start + 1] = -w * xp[0] * g * s
            if tdd is not None:
                J[p.rows, p.cols.start] += w * (d2 + xp[1] ** 2) * tdd
                J[p.rows, p.cols.start + 1] += w * 2.0 * xp[0] * xp[1] * tdd
            for k, e in enumerate(p.extras):
                J[p.rows, p.cols.start + 2 + k] = w * e
        return J

    lower, upper = [], []
    for p in problems:
        lower += [1e-5, 1e-5] + [lo for lo, _ in p.extra_bounds]
        upper += [1e4, 10.0] + [hi for _, hi in p.extra_bounds]
    x0 = np.concatenate([p.x0 for p in problems])
    sol = least_squares(
        residuals,
        x0,
        jac=jacobian,
        bounds=(lower, upper),
        loss="soft_l1",
        method="dogbox",  # bounded; on these small dense problems one evaluation fewer than trf
        f_scale=2.0,
        x_scale="jac",
    )
    r_all = residuals(sol.x)
    J_all = jacobian(sol.x)
    results = []
    for p, scale in zip(problems, scales, strict=True):
        x = sol.x[p.cols]
        r = r_all[p.rows] * scale
        J = J_all[p.rows, p.cols] * scale
        n, n_par = len(r), len(x)
        s2 = robust_sd(r) ** 2 * n / max(1, n - n_par)
        tau_int = autocorrelation_time(r)
        JtJ_inv = np.linalg.pinv(J.T @ J)
        cov = JtJ_inv * s2 * tau_int
        # Systematic sources: a known error e shifts tau_measured by sens * e; the fit's
        # parameters then move by (J^T J)^-1 J^T (sens * e) (least squares is linear there).
        systematic = [(sens[p.inliers], se, dd) for sens, se, dd in p.data.systematic]
        if p.data.tied_inertia:  # d tau / d ratio
            tdd = p.data.theta_ddot[p.inliers]
            systematic.append((x[0] * (d2 + x[1] ** 2) * tdd, p.data.inertia_ratio_se, 0.0))
        # m = a / (g d) and z_c = b / (g m) = (b / a) d: a change of d at fixed (a, b).
        per_d = np.zeros(len(x))
        per_d[:2] = -x[0] / d, x[1] / d
        cov_fixed_d = cov
        for sens, se, dd in systematic:
            if np.isfinite(se) and se > 0:
                shift = JtJ_inv @ (J.T @ sens)
                cov_fixed_d = cov_fixed_d + np.outer(shift, shift) * se**2
                shift = shift + dd * per_d
                cov = cov + np.outer(shift, shift) * se**2
        results.append(
            FitResult(
                mass=float(x[0]),
                z_c=float(x[1]),
                theta_star=float(np.arctan2(d, x[1])),
                friction_arm=float(x[2]) if p.with_friction else 0.0,
                inertia=_inertia(p.data, x, d),
                cov=cov[:2, :2],
                cov_fixed_d=cov_fixed_d[:2, :2],
                n=n,
                n_eff=n / tau_int,
                residual_sd=float(np.sqrt(s2)),
                inliers=p.inliers,
                d=d,
            )
        )
    return results
