"""The tilt theta used by the fit: zeroed at rest, and refined by the contact kinematics.

A tag tracker gives theta at 25-30 Hz with 0.1-0.4 deg of noise and some latency. But while
the ball fingertip stays on a planar face the tilt is a function of where the fingertip
is, which forward kinematics measures far better:
    theta = atan2(x, z) + asin((c - k N) / hypot(x, z))     (x, z: ball centre in {O})
with c the face's standoff from the pivot plus the ball radius and k the face's contact
compliance, where x is the logged ball centre less the arm's yield a P (P the force along
the push: an arm that yields leaves the real ball behind the encoders' one). The loading
ramp measures k + a, and the tilt tells them apart by the friction force, which turns P
away from N in opposite senses on the push and on the retract. Fitting the constants to
all tag frames of a trial and then using the kinematic tilt removes most of the tag noise
and latency from the regressor. The fit is
checked: if the tag disagrees with the kinematics beyond its own noise (a curved face, a
fingertip that slipped, an object that slid or yawed) the smoothed tag tilt is used instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from tipdrake.estimation.segmentation import white_noise_sd

# The tag tilt's scale against the kinematics, 1 SD: a tracker that projects the tag's
# rotation on its camera's axis reads cos(angle) of the tilt, and a real rig's camera sits
# 3-11 deg off the pivot axis. The scale is fitted, so a tag reading low does not shrink
# the kinematic tilt with it.
TAG_SCALE_SD = 0.03
# A scale further from 1 is not a camera's misalignment (cos 18 deg) but a tag that sees
# less rotation than the kinematics imply: the object slides, or the face is not planar.
MAX_TAG_SCALE_ERROR = 0.05
# The prior weight (in units of the tag's noise per unit of scale) that holds the scale at 1.
SCALE_HELD_WEIGHT = 1e6
# The arm's share of the loading ramp's compliance (mean, SD): a stiff arm gives none and
# a yielding one most of it (a real rig's fitted -1.7...+0.5 mm/N), so the prior is the
# middle. Without a loading ramp the arm's yield has a prior of 0 +- ARM_YIELD_SD (m/N).
ARM_SHARE = (0.5, 0.5)
ARM_YIELD_SD = 1e-3


@dataclass
class TiltEstimate:
    theta: np.ndarray  # (N,) rad, the tilt the fit uses
    source: str  # "kinematic" or "tag"
    zero_offset: float  # rad, tag reading at rest, removed
    tag_noise: float  # rad, white noise SD of the tag frames
    standoff: float = float("nan")  # m, c
    compliance: float = float("nan")  # m/N, k
    standoff_se: float = float("nan")
    residual_lowfreq: float = float("nan")  # rad, RMS of the smoothed tag - kinematic residual
    zero_se: float = float("nan")  # rad, standard error of the tag's rest zero
    note: str = ""
    scale: float = float("nan")  # the tag's tilt per radian of the kinematic tilt (fitted)
    # (3, 3) covariance of (standoff, compliance, arm_yield) from the kinematic fit, or None
    constants_cov: np.ndarray | None = None
    arm_yield: float = 0.0  # m/N, a: the logged ball leads the real one by a P


@dataclass
class ContactPrior:
    """What the contact's loading ramp says about the kinematic tilt's constants."""

    standoff: float  # m, c
    standoff_se: float
    compliance: float  # m/N, the face's and the arm's in series (k + a)
    compliance_se: float


def tag_frames(theta: np.ndarray, fresh: np.ndarray) -> np.ndarray:
    """Indexes of samples where a new camera frame arrived (held values repeat between)."""
    change = np.ones(len(theta), bool)
    change[1:] = theta[1:] != theta[:-1]
    return np.flatnonzero(change & fresh)


def refine_tilt(
    t_frames: np.ndarray,
    theta_frames: np.ndarray,
    rest: np.ndarray,
    tipping: np.ndarray,
    t_grid: np.ndarray,
    x_grid: np.ndarray,
    z_grid: np.ndarray,
    n_grid: np.ndarray,
    fallback_grid: np.ndarray,
    prior: ContactPrior | None = None,
    rest_count: float = 0.0,
    push_grid: np.ndarray | None = None,
) -> TiltEstimate:
    """Zero the tag tilt at rest, fit the contact kinematics to it, pick the better tilt.

    Frames (times, tilts; `rest` and `tipping` flag frames out of contact and in the tipping
    part of the trial) are compared with the ball centre's (x, z) in {O} and the contact
    force n on the estimator's grid; the result is on that grid. `fallback_grid` is the tag
    tilt on the grid, used when the kinematics do not explain the tag.

    The fit has five unknowns: the standoff c, the face's compliance k, the arm's yield a
    (with `push_grid`, the force along the push; else 0), what is left of the tag's zero
    offset after rest zeroing (d0, with that zeroing's standard error as a prior) and the
    tag's scale, at most 1 (a tracker off the pivot axis reads the tilt low, so a tag that
    reads high says the kinematic constants are off, and they are refitted to it).
    `prior`, from the contact's loading ramp (where the ball first touched the face and how
    stiff the contact is), anchors c and k + a mechanically: the tag then only
    has to confirm the tilt's shape, not supply its zero. The split of k + a has a prior at
    its middle (ARM_SHARE), which a short tilt range leaves it at. `rest_count`: how many
    frames the camera took at rest, if more than `rest` flags (a tag whose reading does not
    change shows as one frame).
    """
    offset = float(np.median(theta_frames[rest])) if rest.any() else 0.0
    noise = white_noise_sd(theta_frames) if len(theta_frames) > 10 else float("nan")
    white = noise if np.isfinite(noise) and noise > 0 else np.deg2rad(0.2)
    n_rest = max(1.0, float(rest.sum()), rest_count)
    zero_se = white / np.sqrt(n_rest) if rest.any() else np.deg2rad(5.0)
    fallback = fallback_grid - offset
    if tipping.sum() < 10:
        return TiltEstimate(
            fallback,
            "tag",
            offset,
            noise,
            zero_se=zero_se,
            note="too few tag frames to fit the contact kinematics",
        )
    tf = t_frames[tipping]
    push = np.zeros_like(n_grid) if push_grid is None else push_grid
    x, z, n, fp = (np.interp(tf, t_grid, v) for v in (x_grid, z_grid, n_grid, push))
    y = theta_frames[tipping] - offset
    rho0 = np.hypot(x, z)
    if prior is None:
        prior = ContactPrior(
            float(np.median(rho0 * np.sin(y - np.arctan2(x, z)))), np.inf, 0.0, np.inf
        )
    # Priors as extra least-squares rows L params = mu, in units of the tag's noise.
    total_se = prior.compliance_se
    share_sd = ARM_SHARE[1] * prior.compliance if np.isfinite(total_se) else ARM_YIELD_SD
    L = np.array(
        [
            [1.0, 0.0, 0.0, 0.0, 0.0],  # c
            [0.0, 1.0, 1.0, 0.0, 0.0],  # k + a, the loading ramp's
            [0.0, 0.0, 1.0, 0.0, 0.0],  # a
            [0.0, 0.0, 0.0, 1.0, 0.0],  # d0
            [0.0, 0.0, 0.0, 0.0, 1.0],  # scale
        ]
    )
    mu = np.array([prior.standoff, prior.compliance, ARM_SHARE[0] * prior.compliance, 0.0, 1.0])
    se = np.array([prior.standoff_se, total_se, share_sd, zero_se, TAG_SCALE_SD])
    if push_grid is None:
        mu[2], se[2] = 0.0, 1e-12 * white  # no push force: no arm yield to fit
    w = np.where(np.isfinite(se), white / se, 0.0)
    start = np.array([mu[0], (1 - ARM_SHARE[0]) * mu[1], mu[2], 0.0, 1.0])
    if push_grid is None:
        start[1] = mu[1]

    def model(params):
        c, k, a, d0, scale = params
        xa = x - a * fp
        rho = np.hypot(xa, z)
        u = np.clip(c - k * n, -0.999 * rho, 0.999 * rho)
        root = np.sqrt(rho**2 - u**2)
        kin = np.arctan2(xa, z) + np.arcsin(u / rho)
        dkin_dx = (z - u * xa / root) / rho**2
        J = np.column_stack(
            [scale / root, -scale * n / root, -scale * fp * dkin_dx, np.ones_like(kin), kin]
        )
        return scale * kin + d0, J

    # Gauss-Newton on five parameters, vectorised: a handful of iterations converge and
    # cost microseconds, where scipy.optimize's per-call overhead would dominate the budget.
    def solve(w):
        """The fit with the priors weighted by w, and their normal matrix (the covariance's)."""
        Lw = L * w[:, None]
        P = Lw.T @ Lw
        fit = start
        for _ in range(10):
            fitted, J = model(fit)
            step = np.linalg.solve(
                J.T @ J + P + 1e-12 * np.eye(5), J.T @ (y - fitted) + Lw.T @ (w * (mu - L @ fit))
            )
            fit = fit + step
            if abs(step[0]) < 1e-10:
                break
        return fit, P

    params, P = solve(w)
    if params[4] > 1.0:
        # A projection reads the tilt low, never high: a scale above 1 is the kinematic
        # constants' error leaking into it, so the scale is held at 1 and they are refitted.
        params, P = solve(np.where(np.arange(5) == 4, SCALE_HELD_WEIGHT, w))
    fitted, J = model(params)
    c, k, a, d0, scale = params
    resid = y - fitted
    s2 = max(float(resid @ resid) / max(1, len(resid) - 5), white**2)
    cov = np.linalg.inv(J.T @ J + P + 1e-12 * np.eye(5)) * s2
    c_se = float(np.sqrt(cov[0, 0]))
    # Low-frequency residual: what averaging over ~0.5 s of frames leaves.
    rate = len(tf) / max(1e-9, float(tf[-1] - tf[0]))
    m = int(np.clip(round(0.5 * rate), 1, len(resid)))
    low_rms = float(np.sqrt(np.mean(uniform_filter1d(resid, m, mode="nearest") ** 2)))
    tolerance = max(np.deg2rad(0.15), 0.03 * float(np.ptp(y)), 3.0 * white / np.sqrt(m))
    note = ""
    if low_rms > tolerance:
        note = (
            f"tag and contact kinematics disagree by {np.rad2deg(low_rms):.2f} deg "
            "(curved face, slip or yaw): using the smoothed tag tilt"
        )
    elif abs(scale - 1.0) > MAX_TAG_SCALE_ERROR:
        note = (
            f"the tag reads {100 * scale:.0f} % of the contact kinematics' tilt (slip, or a "
            f"tracker off the pivot axis; {100 * MAX_TAG_SCALE_ERROR:.0f} % is the most a "
            "camera's misalignment explains): using the smoothed tag tilt"
        )
    if note:
        return TiltEstimate(
            fallback,
            "tag",
            offset,
            noise,
            c,
            k,
            c_se,
            low_rms,
            zero_se,
            note=note,
            scale=scale,
            arm_yield=a,
        )
    xa_g = x_grid - a * push
    rho_g = np.hypot(xa_g, z_grid)
    u_g = np.clip(c - k * n_grid, -0.999 * rho_g, 0.999 * rho_g)
    theta_kin = np.arctan2(xa_g, z_grid) + np.arcsin(u_g / rho_g)
    theta_kin = np.where(n_grid > 0, np.maximum(theta_kin, 0.0), 0.0)
    return TiltEstimate(
        theta_kin,
        "kinematic",
        offset + d0,
        noise,
        c,
        k,
        c_se,
        low_rms,
        zero_se,
        scale=scale,
        constants_cov=cov[:3, :3],
        arm_yield=a,
    )
