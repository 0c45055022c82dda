"""From one trial to (m, z_c, theta*) for the push, the retract and both combined.

This is the single code path used offline (`tipdrake estimate`) and online (the estimator
LeafSystem re-runs it on the samples so far). Data that cannot support an estimate is
refused with a reason instead of being fitted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from tipdrake.estimation.anomalies import sensor_anomalies
from tipdrake.estimation.conditioning import (
    FilterSettings,
    block_all,
    block_mean,
    block_size,
    despike_decimate,
    smooth,
    smooth_derivative,
)
from tipdrake.estimation.fit import Z95, FitData, FitResult, fit_models, linear_estimate
from tipdrake.estimation.latency import MAX_LATENCY_S, LatencyEstimate, calibrate_latency
from tipdrake.estimation.lift_off import lift_off_tilt
from tipdrake.estimation.pivot_check import EstimateWarning, PivotFit, fit_pivot
from tipdrake.estimation.segmentation import Segmentation, segment, white_noise_sd
from tipdrake.estimation.tilt import (
    ARM_SHARE,
    ARM_YIELD_SD,
    ContactPrior,
    TiltEstimate,
    refine_tilt,
    tag_frames,
)
from tipdrake.mechanics import cross, face_tangent, pivot_torque, theta_star
from tipdrake.trial import Trial
from tipdrake.vision.quaternion import average

MIN_FIT_SAMPLES = 15
MIN_TILT = np.deg2rad(0.5)
MIN_FORCE_DROP = 0.10  # the force must fall at least 10 % below its peak: tipping happened
WINDOW_TRIM = 0.15  # fraction of each phase's ends left out by the window-sensitivity fit


@dataclass
class EstimatorSettings:
    filters: FilterSettings = field(default_factory=FilterSettings)
    min_spearman: float = -0.8  # force must fall with the tilt at least this monotonically
    max_slide_ratio: float = 1.5
    max_slide_excess: float = 0.003  # m
    # rad: tipping samples below this tilt (or a fifth of the trial's largest, if less) are
    # left out of the fit. Until the base has lifted clear, the table still bears on a strip
    # inside the pivot edge (a compliant base, a rounded edge): its reaction has a torque
    # about the pivot line that the model has no term for (CHANGELOG.md has what it cost).
    min_fit_tilt: float = float(np.deg2rad(1.0))
    # With the log's tool_mass, the object's inertia about the pivot is taken as (1 + ratio)
    # m (d^2 + z_c^2): a uniform box's own inertia about its CoM is 1/3 of its CoM's
    # m (d^2 + z_c^2), an upright cylinder's 1/4-1/3, a bottom-heavy object's less. The SE
    # covers that range in the interval.
    inertia_ratio: float = 1.0 / 3.0
    inertia_ratio_se: float = 0.15


@dataclass
class Estimate:
    status: str  # "ok" or "refused"
    reason: str = ""
    push: FitResult | None = None
    retract: FitResult | None = None
    combined: FitResult | None = None
    truth: dict | None = None  # {"mass", "z_c", "theta_star"}
    f_max: float = float("nan")
    f_safe: float = float("nan")
    eta: float | None = None
    fit_ms: float = float("nan")
    max_theta: float = float("nan")
    # s, the tag's latency: the logged tilt_age's median at its frames, or the calibrated
    # one when the log has no tilt_age (NaN: neither).
    tilt_latency_s: float = float("nan")
    # The tag's tilt per radian of the contact kinematics' (tilt.py): below 1 by cos(angle)
    # for a tracker that projects on a camera axis off the pivot axis (NaN: not fitted).
    tilt_scale: float = float("nan")
    # m/N, how far the logged fingertip leads the ball per newton along the push: the arm's
    # share of the contact compliance, from the kinematic tilt fit (NaN: not fitted).
    arm_yield: float = float("nan")
    # Without com_xy, one push fixes only m d and m z_c (and theta*): the fits' mass and z_c
    # are then those moments over the stand-in d (trial.UNKNOWN_D), and the output gives the
    # moments with their intervals, mass and z_c as null.
    moments_only: bool = False
    # rad, the lowest tilt fitted: where lift-off ends, found from the data (lift_off.py),
    # never below EstimatorSettings.min_fit_tilt (or a fifth of the range)
    lift_off_tilt: float = float("nan")
    pivot_fit: PivotFit | None = None  # is it a rigid body on the declared edge?
    warnings: list[EstimateWarning] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    # Conditioned series for plots (full length of the trial).
    series: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def moments(self, r: FitResult | None = None) -> dict | None:
        """m d (kg m) and m z_c (kg m^2) of a fit (the combined by default), with their 95 %
        intervals from its covariance: what the data fix whatever d is."""
        r = r or self.combined
        if r is None:
            return None
        m, z, cov = r.mass * r.d, r.mass * r.z_c, r.cov_fixed_d
        sd_md = float(np.sqrt(cov[0, 0])) * r.d
        grad = np.array([r.z_c, r.mass])  # d (m z) / d (m, z)
        sd_mz = float(np.sqrt(grad @ cov @ grad))
        return {
            "m_d": m,
            "m_d_ci95": [m - Z95 * sd_md, m + Z95 * sd_md],
            "m_z_c": z,
            "m_z_c_ci95": [z - Z95 * sd_mz, z + Z95 * sd_mz],
        }

    def rel_error(self) -> dict | None:
        if self.truth is None or self.combined is None or self.moments_only:
            return None
        c = self.combined
        return {
            "mass": (c.mass - self.truth["mass"]) / self.truth["mass"],
            "z_c": (c.z_c - self.truth["z_c"]) / self.truth["z_c"],
            "theta_star": (c.theta_star - self.truth["theta_star"]) / self.truth["theta_star"],
        }

    def to_json(self) -> dict:
        """The DESIGN.md output contract (plus 'notes', an extension)."""
        out: dict = {"status": self.status}
        if not self.ok:
            out["reason"] = self.reason
        known = not self.moments_only
        for name in ("push", "retract"):
            r = getattr(self, name)
            if r is not None:
                out[name] = {
                    "mass": r.mass if known else None,
                    "z_c": r.z_c if known else None,
                    "theta_star": r.theta_star,
                }
        if self.combined is not None:
            c = self.combined
            out["combined"] = {
                "mass": c.mass if known else None,
                "z_c": c.z_c if known else None,
                "theta_star": c.theta_star,
                "mass_ci95": list(c.mass_ci95) if known else None,
                "z_c_ci95": list(c.z_c_ci95) if known else None,
                "theta_star_ci95": list(c.theta_star_ci95),
            }
            out["moments"] = self.moments()
        if self.truth is not None:
            out["truth"] = dict(self.truth)
        rel = self.rel_error()
        if rel is not None:
            out["rel_error"] = rel
        out.update(
            {
                "f_max": _num(self.f_max),
                "f_safe": _num(self.f_safe),
                "eta": self.eta,
                "fit_ms": _num(self.fit_ms),
                "max_theta": _num(self.max_theta),
            }
        )
        if np.isfinite(self.tilt_latency_s):
            out["tilt_latency_s"] = float(self.tilt_latency_s)
        if np.isfinite(self.tilt_scale):
            out["tilt_scale"] = float(self.tilt_scale)
        if np.isfinite(self.arm_yield):
            out["arm_yield"] = float(self.arm_yield)
        if np.isfinite(self.lift_off_tilt):
            out["lift_off_tilt"] = float(self.lift_off_tilt)
        if self.pivot_fit is not None:
            out["pivot_fit"] = self.pivot_fit.to_json()
        out["warnings"] = [w.to_json() for w in self.warnings]
        if self.notes:
            out["notes"] = list(self.notes)
        return out


def _num(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class Refused(Exception):
    """The data cannot support an estimate; the message is the reason."""


def estimate(trial: Trial, settings: EstimatorSettings | None = None) -> Estimate:
    """Estimate from one trial. Never raises on bad data: returns status 'refused'."""
    settings = settings or EstimatorSettings()
    start = time.perf_counter()
    geometry = trial.meta.geometry()
    truth = None
    if trial.meta.truth is not None:
        truth = dict(trial.meta.truth)
        truth["theta_star"] = theta_star(geometry.d, truth["z_c"])
    result = Estimate(status="refused", truth=truth, eta=trial.meta.eta)
    if trial.meta.com_xy is None:
        result.moments_only = True
        if truth is not None:
            truth.pop("theta_star")  # needs d
        result.notes.append(
            "no com_xy: one push fixes only m d and m z_c (and theta*); mass and z_c need the "
            "planar CoM (com_xy in the sidecar)"
        )
    try:
        _run(trial, settings, result)
        result.status = "ok"
    except Refused as e:
        result.reason = str(e)
    result.fit_ms = (time.perf_counter() - start) * 1e3
    return result


def _run(trial: Trial, settings: EstimatorSettings, out: Estimate) -> None:
    if len(trial) < 4 * MIN_FIT_SAMPLES or trial.t[-1] <= trial.t[0]:
        raise Refused(f"only {len(trial)} samples: the trial stopped before it began")
    geometry = trial.meta.geometry()
    g, d = geometry.gravity, geometry.d
    fs = trial.sample_rate
    fl = settings.filters
    # The fit grid: despiked, block-averaged samples at fl.fit_rate_hz.
    block = block_size(fs, fl)
    t = block_mean(trial.t, block)
    rate = fs / block
    force_raw = despike_decimate(trial.force, fs, fl)
    p = block_mean(trial.p, block)
    try:
        seg = segment(t, force_raw, p, geometry.push_direction)
    except ValueError as e:
        raise Refused(str(e)) from None
    out.warnings.extend(sensor_anomalies(trial, t[seg.contact[0]], t[seg.contact[1] - 1]))
    if seg.baseline_from == "none":
        out.notes.append("no force samples out of contact: the log's tare is trusted as is")
    requested = trial.meta.extra.get("eta_requested")
    if requested is not None and trial.meta.eta is not None:
        out.notes.append(
            f"eta raised from {requested:g} to {trial.meta.eta:.3f} during the push: the "
            "smallest the theta* watchdog could guarantee at that speed"
        )
    force = smooth(force_raw, rate, fl) - seg.baseline
    tool_mass = trial.meta.tool_mass
    if tool_mass is not None:
        # The F/T reads the tool's m_tool a too; the fingertip's acceleration comes from the
        # joint encoders (smooth), so it is removed here rather than fitted.
        force = force - tool_mass * smooth_derivative(p, rate, fl, deriv=2)
    mag = np.linalg.norm(force, axis=1)
    p_O = geometry.to_pivot_frame(p)
    tau = pivot_torque(geometry, p, force)
    normal = np.where(_in(seg.contact, len(t)), mag, 0.0)
    along_push = np.where(_in(seg.contact, len(t)), force @ geometry.push_direction, 0.0)

    # Tag frames: rest (out of contact, with margin) and tipping windows, by time.
    frames = tag_frames(trial.theta, trial.fresh)
    # A frame is dated when it was captured: a camera's latency would otherwise lag the tag
    # behind the kinematic tilt it anchors.
    t_fr, th_fr = trial.t[frames], trial.theta[frames]
    margin = 0.2

    def at_rest(times: np.ndarray) -> np.ndarray:
        return (times < t[seg.contact[0]] - margin) | (times > t[seg.contact[1] - 1] + margin)

    prior = _standoff_at_touch(trial, geometry, seg, t)
    if trial.tilt_age is not None:
        t_fr = t_fr - trial.tilt_age[frames]
        arrivals = trial.tilt_age[frames]
        out.tilt_latency_s = float(np.median(arrivals)) if len(arrivals) else float("nan")
    else:
        latency = _calibrate_latency(
            t_fr, th_fr, at_rest(t_fr), seg, t, p_O, normal, along_push, prior
        )
        if latency is not None:
            t_fr = t_fr - latency.latency_s
            out.tilt_latency_s = latency.latency_s
            out.notes.append(
                f"tag latency not logged: calibrated at {1e3 * latency.latency_s:.0f} ms "
                f"(+- {1e3 * latency.se_s:.0f}) against the contact kinematics"
            )

    rest = at_rest(t_fr)
    tip_fr = ((t_fr >= t[seg.push[0]]) & (t_fr < t[seg.push[1] - 1])) | (
        (t_fr >= t[seg.retract[0]]) & (t_fr < t[seg.retract[1] - 1])
    )
    # A tag that reads the same while the object rests repeats one value, and frames found
    # by a change of value undercount the rest (an ideal tag gives one frame), which would
    # leave the tilt's zero unpinned. The camera's rate (from the tipping frames) over the
    # rest time counts them.
    n_tip = int(tip_fr.sum())
    span = float(np.ptp(t_fr[tip_fr])) if n_tip > 1 else 0.0
    rest_s = float(np.count_nonzero(at_rest(trial.t) & trial.fresh)) / trial.sample_rate
    rest_count = rest_s * (n_tip - 1) / span if span > 0 else 0.0
    fresh_grid = block_all(trial.fresh, block)
    theta_fill = np.interp(trial.t, t_fr, th_fr) if len(frames) else np.zeros(len(trial))
    fallback = smooth(block_mean(theta_fill, block), rate, fl)
    tilt = refine_tilt(
        t_fr,
        th_fr,
        rest,
        tip_fr,
        t,
        p_O[:, 0],
        p_O[:, 2],
        normal,
        fallback,
        prior,
        rest_count,
        along_push,
    )
    if tilt.note:
        out.notes.append(tilt.note)
    if tilt.source == "kinematic" and tilt.arm_yield != 0.0:
        # The arm yields: the ball is behind the encoders' fingertip, and so is the lever.
        out.arm_yield = tilt.arm_yield
        p = p - np.outer(tilt.arm_yield * along_push, geometry.push_direction)
        p_O = geometry.to_pivot_frame(p)
        tau = pivot_torque(geometry, p, force)
    out.tilt_scale = tilt.scale
    theta = tilt.theta
    f_t = np.einsum("ij,ij->i", force, face_tangent(geometry, theta))
    out.pivot_fit = _fit_pivot(
        trial, frames, t_fr, th_fr, rest, tip_fr, tilt, t, p_O, normal, settings.min_fit_tilt
    )
    out.warnings.extend(out.pivot_fit.warnings)

    out.f_max = float(mag[seg.push[0]])
    if out.eta is not None:
        out.f_safe = out.eta * out.f_max
    push_idx = np.arange(*seg.push)
    out.max_theta = float(np.max(theta[seg.contact[0] : seg.contact[1]]))
    out.series = {
        "t": t,
        "theta": theta,
        "tau": tau,
        "force": mag,
        "f_t": f_t,
        "push": seg.push,
        "retract": seg.retract,
        "contact": seg.contact,
        "tilt_source": tilt.source,
    }
    _check(settings, theta, mag, push_idx, p_O)

    usable = fresh_grid if tilt.source == "tag" else np.ones(len(t), bool)
    systematic = [
        (s_i, float(se), 0.0)
        for s_i, se in zip(_baseline_sensitivity(geometry, p).T, seg.baseline_se, strict=True)
    ]
    systematic += _prior_sources(trial.meta, geometry, force, len(t))
    if any(w.code == "rotation_centre_moves" for w in out.warnings):
        systematic += _pivot_sources(geometry, force, abs(out.pivot_fit.centre_shift))
    if any(w.code == "pivot_point" for w in out.warnings):
        systematic += _pivot_sources(geometry, force, out.pivot_fit.point_error)
    slope = _model_slope(theta, tau, seg)
    systematic.append(_lift_off_source(theta, tau, seg, d, out.max_theta))
    systematic.append(
        (
            slope,
            tilt.zero_se
            if tilt.source == "kinematic"
            else tilt.tag_noise / np.sqrt(max(1, int(rest.sum()))),
            0.0,
        )
    )
    if tilt.source == "kinematic" and tilt.constants_cov is not None:
        systematic += _kinematic_sources(tilt, geometry, p_O, force, normal, along_push, slope)
    elif np.isfinite(tilt.compliance):
        total = tilt.compliance + tilt.arm_yield
        if total > 0:
            systematic.append(_arm_yield_source(geometry, force, normal, total))
    # I theta'': the tilt's second derivative, from the kinematic tilt (smooth: encoders);
    # a tag tilt's second derivative is noise, so without it the term is left out.
    theta_ddot = None
    if tilt.source == "kinematic":
        theta_ddot = smooth_derivative(theta, rate, fl, deriv=2)
    data = FitData(
        theta,
        tau,
        f_t,
        systematic,
        theta_ddot,
        # The tied inertia needs d; without com_xy it is a free parameter.
        settings.inertia_ratio if tool_mass is not None and not out.moments_only else None,
        settings.inertia_ratio_se,
    )

    floor = min(settings.min_fit_tilt, 0.2 * out.max_theta)
    cut = lift_off_tilt(theta, tau, [seg.push, seg.retract], floor)
    out.lift_off_tilt = cut
    if cut > floor:
        out.notes.append(
            f"lift-off: the torque lies below the rigid-edge model up to {np.rad2deg(cut):.2f} "
            f"deg (the table still bears inside the pivot edge); fitted from there"
        )
    push_win, retract_win = _lifted(theta, seg, cut)
    out.series.update(push_fit=push_win, retract_fit=retract_win)
    push_sel = np.arange(*push_win)[usable[push_win[0] : push_win[1]]]
    retract_sel = np.arange(*retract_win)[usable[retract_win[0] : retract_win[1]]]
    for name, sel in (("push", push_sel), ("retract", retract_sel)):
        if len(sel) < MIN_FIT_SAMPLES:
            raise Refused(
                f"too few samples in the tipping part of the {name} ({len(sel)} at "
                f"{rate:.0f} Hz; need {MIN_FIT_SAMPLES})"
            )
    both = np.concatenate([push_sel, retract_sel])
    trimmed = np.concatenate([_trim(push_sel, WINDOW_TRIM), _trim(retract_sel, WINDOW_TRIM)])
    try:
        out.push, out.retract, out.combined = fit_models(
            [
                (data.subset(push_sel), False),
                (data.subset(retract_sel), False),
                (data.subset(both), True),
            ],
            d,
            g,
        )
        # Model error the noise model does not know (contact dynamics, compliance, a pivot
        # that is not quite an edge) shows as estimates that depend on which part of the
        # tipping is fitted: the shift when the ends of each phase (onset, reversal) are
        # left out is added to the interval as one more standard error. The linear solution
        # of both windows measures that shift for a fraction of a full refit's cost.
        base = linear_estimate(data.subset(both), d, g)
        shifts = [linear_estimate(data.subset(trimmed), d, g) - base]
        # Lift-off that lasts most of a short tilt range cannot be told from the line: the
        # shift when the lower half of what is left above the cut is left out too is one
        # more standard error, large exactly when the range is short.
        upper = both[theta[both] >= cut + 0.5 * (out.max_theta - cut)]
        in_push = upper < seg.push[1]
        if min(in_push.sum(), (~in_push).sum()) >= MIN_FIT_SAMPLES:
            shifts.append(linear_estimate(data.subset(upper), d, g) - base)
    except (ValueError, np.linalg.LinAlgError) as e:
        raise Refused(f"fit failed: {e}") from None
    c = out.combined
    for shift in shifts:
        c.cov = c.cov + np.outer(shift, shift)
        c.cov_fixed_d = c.cov_fixed_d + np.outer(shift, shift)
    if c.z_c <= 1.01e-5 or c.mass <= 1.01e-5:
        raise Refused("fit ran into its bounds (non-physical mass or CoM height)")


def _calibrate_latency(
    t_fr: np.ndarray,
    th_fr: np.ndarray,
    rest: np.ndarray,
    seg: Segmentation,
    t: np.ndarray,
    p_O: np.ndarray,
    normal: np.ndarray,
    along_push: np.ndarray,
    prior: ContactPrior | None,
) -> LatencyEstimate | None:
    """The tag latency from the frames logged while in contact (and up to MAX_LATENCY_S
    after it, as they were captured earlier), zeroed at rest, against the kinematics with
    the loading ramp's standoff and compliance (or the frames' own median standoff)."""
    offset = float(np.median(th_fr[rest])) if rest.any() else 0.0
    y = th_fr - offset
    span = (t_fr >= t[seg.contact[0]]) & (t_fr <= t[seg.contact[1] - 1] + MAX_LATENCY_S)
    arm_sd = ARM_YIELD_SD
    noise = white_noise_sd(th_fr) if len(th_fr) > 10 else float("nan")
    if prior is not None:
        standoff, compliance = prior.standoff, prior.compliance
        arm_sd = ARM_SHARE[1] * compliance
    else:
        x = np.interp(t_fr[span], t, p_O[:, 0])
        z = np.interp(t_fr[span], t, p_O[:, 2])
        tipping = y[span] > MIN_TILT
        if tipping.sum() < 20:
            return None
        rho, base = np.hypot(x[tipping], z[tipping]), np.arctan2(x[tipping], z[tipping])
        standoff, compliance = float(np.median(rho * np.sin(y[span][tipping] - base))), 0.0
    return calibrate_latency(
        t_fr[span],
        y[span],
        t,
        p_O[:, 0],
        p_O[:, 2],
        normal,
        standoff,
        compliance,
        push_grid=along_push,
        arm_prior=(ARM_SHARE[0] * compliance, arm_sd),
        tag_noise=noise if np.isfinite(noise) and noise > 0 else float(np.deg2rad(0.2)),
    )


def _standoff_at_touch(
    trial: Trial, geometry, seg: Segmentation, t_grid: np.ndarray
) -> ContactPrior | None:
    """Where the ball centre was when it first touched the face, and how stiff the contact
    is, as priors for the kinematic tilt.

    On the contact's loading ramp (theta = 0) the force grows with the finger's advance; a
    line through its lower part (5-50 % of the peak), at the full sample rate, meets zero
    force where the ball met the upright face. The standard error adds the line's own
    uncertainty and a fifth of the ramp's length for its curvature (a Hertzian contact
    stiffens as it loads); the line's slope is the contact stiffness (30 % uncertainty, as
    the tipping contact is not quite the loading one). None when the ramp is too short.
    """
    t0 = t_grid[seg.contact[0]] - 0.1
    t1 = t_grid[seg.push[0]]
    sel = (trial.t >= t0) & (trial.t <= t1)
    if sel.sum() < 8:
        return None
    base = np.array([np.interp(trial.t[sel], t_grid, seg.baseline[:, i]) for i in range(3)]).T
    # The push-direction component: unbiased at low force, unlike a magnitude of noise.
    n = (trial.force[sel] - base) @ geometry.push_direction
    x = geometry.to_pivot_frame(trial.p[sel])[:, 0]
    peak = float(np.max(n))
    floor = max(0.05 * peak, 4.0 * white_noise_sd(n))
    above = np.flatnonzero(n > 0.5 * peak)
    if len(above) == 0:
        return None
    below = np.flatnonzero(n[: above[0]] < floor)
    if len(below) == 0:
        return None
    ramp = np.zeros(len(n), bool)
    ramp[below[-1] : above[0] + 1] = True
    if ramp.sum() < 5 or np.ptp(x[ramp]) <= 0:
        return None
    A = np.column_stack([np.ones(ramp.sum()), x[ramp]])
    coef, *_ = np.linalg.lstsq(A, n[ramp], rcond=None)
    if coef[1] <= 0:
        return None
    x0 = -coef[0] / coef[1]
    resid = n[ramp] - A @ coef
    s2 = float(resid @ resid) / max(1, ramp.sum() - 2)
    cov = s2 * np.linalg.inv(A.T @ A)
    grad = np.array([-1.0 / coef[1], coef[0] / coef[1] ** 2])  # d x0 / d (a, b)
    se_line = float(np.sqrt(grad @ cov @ grad))
    length = float(np.ptp(x[ramp])) / 0.45  # the whole ramp's length, from its lower half
    compliance = 1.0 / float(coef[1])
    return ContactPrior(
        -float(x0), float(np.hypot(se_line, 0.2 * length)), compliance, 0.3 * compliance
    )


def _kinematic_sources(tilt: TiltEstimate, geometry, p_O, force, normal, along_push, slope) -> list:
    """The kinematic tilt's constants (standoff c, compliance k, arm yield a) as error
    sources, along the principal axes of their joint covariance: the tag cannot tell a
    compliance from a tilt scale (the force falls as the tilt grows), so they move
    together, and treating them as independent would count their shared part twice. The
    arm's yield moves the torque's lever as well as the tilt."""
    x, z = p_O[:, 0], p_O[:, 2]
    rho = np.hypot(x, z)
    u = np.clip(tilt.standoff - tilt.compliance * normal, -0.999 * rho, 0.999 * rho)
    root = np.sqrt(rho**2 - u**2)
    per_c = 1.0 / root  # d theta / d c
    per_a = -along_push * (z - u * x / root) / rho**2  # d theta / d a
    lever = np.cross(force, geometry.axis) @ geometry.push_direction  # d tau / d q
    per = np.column_stack(
        [slope * per_c, -slope * normal * per_c, slope * per_a - lever * along_push]
    )
    variances, axes = np.linalg.eigh(tilt.constants_cov)
    return [
        (per @ axis, float(np.sqrt(var)), 0.0)
        for var, axis in zip(variances, axes.T, strict=True)
        if var > 0
    ]


def _arm_yield_source(geometry, force: np.ndarray, normal: np.ndarray, compliance: float):
    """Where the tag tilt is used, the arm's share of the contact compliance is not fitted:
    the contact point along the push is uncertain by ARM_SHARE's SD x compliance x force
    (the loading ramp measures the face's and the arm's in series, and a yielding arm's
    lever moves with the ball)."""
    per_push = np.cross(force, geometry.axis) @ geometry.push_direction  # d tau / d q
    return (per_push * compliance * normal, ARM_SHARE[1], 0.0)


# A real base may bear inside its pivot edge until it has lifted clear, at up to
# LIFT_OFF_CLEAR (real-rig.md: 2-2.5 deg on the soda bottle and the monitor), by an inset of
# a few millimetres (1 SD: LIFT_OFF_INSET_SD). The fit starts where the data show lift-off
# ending (lift_off.py), which they do when the upper half of the tilt range is clear of it;
# a lift-off that lasts most of a short range bends no part of it, and nothing in the data
# tells it from the rigid line.
LIFT_OFF_CLEAR = float(np.deg2rad(2.5))
LIFT_OFF_INSET_SD = 0.002


def _lift_off_source(
    theta: np.ndarray, tau: np.ndarray, seg: Segmentation, d: float, max_theta: float
):
    """A support inset that fades out by LIFT_OFF_CLEAR, as an error source: the reaction's
    moment about the pivot, m g inset (1 - theta / LIFT_OFF_CLEAR), below the line. Its SD
    falls from LIFT_OFF_INSET_SD for a range within LIFT_OFF_CLEAR to 0 for one twice as
    long, whose upper half shows the rigid line that lift-off is detected against."""
    mg = float(tau[seg.push[0]]) / d  # the torque at the onset is m g d
    fade = np.clip(1.0 - theta / LIFT_OFF_CLEAR, 0.0, 1.0)
    unresolved = float(np.clip(2.0 - max_theta / LIFT_OFF_CLEAR, 0.0, 1.0))
    return (-mg * fade * np.cos(theta), LIFT_OFF_INSET_SD * unresolved, 0.0)


def _model_slope(theta: np.ndarray, tau: np.ndarray, seg: Segmentation) -> np.ndarray:
    """d tau / d theta of the model, from a linear fit over the tipping samples: how a tilt
    error moves the torque the fit expects (used to carry tilt errors into the CI)."""
    sel = np.r_[seg.push[0] : seg.push[1], seg.retract[0] : seg.retract[1]]
    A = np.column_stack([np.cos(theta[sel]), -np.sin(theta[sel])])
    (a, b), *_ = np.linalg.lstsq(A, tau[sel], rcond=None)
    return -(a * np.sin(theta) + b * np.cos(theta))


def _lifted(theta: np.ndarray, seg: Segmentation, tilt: float):
    """The push from when the tilt first reaches `tilt`, the retract until it last leaves it.

    Cut by time, not sample by sample: a noisy tilt picked by its own value would keep only
    the samples whose noise is positive."""
    (p0, p1), (r0, r1) = seg.push, seg.retract
    up = np.flatnonzero(theta[p0:p1] >= tilt)
    down = np.flatnonzero(theta[r0:r1] >= tilt)
    push = (p0 + int(up[0]), p1) if len(up) else (p1, p1)
    retract = (r0, r0 + int(down[-1]) + 1) if len(down) else (r0, r0)
    return push, retract


def _trim(idx: np.ndarray, fraction: float) -> np.ndarray:
    k = int(len(idx) * fraction)
    return idx[k : len(idx) - k]


def _in(rng: tuple[int, int], n: int) -> np.ndarray:
    m = np.zeros(n, bool)
    m[rng[0] : rng[1]] = True
    return m


def _check(settings, theta, mag, push_idx, p_O):
    """Refuse data that cannot carry an estimate; each reason says what was seen."""
    if len(push_idx) < 3:
        raise Refused("no tipping: the force peaked at the reversal (never fell)")
    f_peak = mag[push_idx[0]]
    f_low = float(np.min(mag[push_idx]))
    if f_low > (1.0 - MIN_FORCE_DROP) * f_peak:
        raise Refused(
            f"no tipping: the push force never fell below {100 * f_low / f_peak:.0f} % of its "
            f"peak {f_peak:.2f} N"
        )
    th_max = float(np.max(theta[push_idx]))
    if th_max < MIN_TILT:
        raise Refused(
            f"tilt range too small: {np.rad2deg(th_max):.2f} deg (need "
            f"{np.rad2deg(MIN_TILT):.1f} deg)"
        )
    rho = _rank_correlation(theta[push_idx], mag[push_idx])
    if not np.isfinite(rho) or rho > settings.min_spearman:
        raise Refused(
            f"force does not fall monotonically with the tilt during the push (Spearman "
            f"rho {rho:.2f}, need <= {settings.min_spearman})"
        )
    travel = float(p_O[push_idx[-1], 0] - p_O[push_idx[0], 0])
    explained = float(np.hypot(p_O[push_idx[0], 0], p_O[push_idx[0], 2])) * float(
        theta[push_idx[-1]] - theta[push_idx[0]]
    )
    if (
        travel > settings.max_slide_ratio * max(explained, 0.0)
        and travel - explained > settings.max_slide_excess
    ):
        raise Refused(
            f"sliding detected: the fingertip advanced {1e3 * travel:.1f} mm while the tilt "
            f"explains {1e3 * explained:.1f} mm"
        )


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rho without ties handling (continuous data): scipy.stats.spearmanr costs
    half a millisecond of input checking, a quarter of the whole estimate's budget."""
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def _fit_pivot(
    trial, frames, t_fr, th_fr, rest, tip_fr, tilt, t, p_O, normal, cut: float
) -> PivotFit:
    """The pivot fit (pivot_check.py) on the tipping frames at their capture times."""
    if tip_fr.sum() == 0 or not np.isfinite(tilt.compliance):
        return PivotFit()
    tf = t_fr[tip_fr]
    x, z, n = (np.interp(tf, t, v) for v in (p_O[:, 0], p_O[:, 2], normal))
    y = th_fr[tip_fr] - tilt.zero_offset
    quat = quat_rest = tag_p = None
    if trial.quat is not None and rest.any():
        quat = trial.quat[frames][tip_fr]
        quat_rest = average(trial.quat[frames][rest])
        if trial.tag_p is not None:
            tag_p = trial.tag_p[frames][tip_fr]
    geometry = trial.meta.geometry()
    return fit_pivot(
        y,
        x,
        z,
        n,
        tilt.compliance,
        cut,
        quat,
        quat_rest,
        trial.meta.pivot_axis,
        tag_p,
        geometry.pivot_point,
        geometry.push_direction,
    )


def _pivot_sources(geometry, force: np.ndarray, sd: float) -> list:
    """A pivot uncertain by `sd` along the push (which moves d) and up (FitData.systematic)."""
    per_pivot = -np.cross(force, geometry.axis)  # d tau / d pivot
    return [(per_pivot @ geometry.push_direction, sd, 1.0), (per_pivot[:, 2], sd, 0.0)]


def _prior_sources(meta, geometry, force: np.ndarray, n: int) -> list:
    """The declared priors' uncertainties as error sources of the fit (FitData.systematic).

    com_xy_sd (1 SD per horizontal axis): the CoM along the push moves d the other way.
    pivot_sd (1 SD per axis): the pivot along the push moves d with it and every sample's
    lever, up it moves the levers only; along its own axis it changes nothing."""
    out = []
    if meta.com_xy_sd:
        out.append((np.zeros(n), float(meta.com_xy_sd), -1.0))
    if meta.pivot_sd:
        out += _pivot_sources(geometry, force, float(meta.pivot_sd))
    return out


def _baseline_sensitivity(geometry, p_W: np.ndarray) -> np.ndarray:
    """d tau / d (force bias along x, y, z of W) per sample: axis . (r x e_i) = (axis x r)_i."""
    return cross(geometry.axis, p_W - geometry.pivot_point)
