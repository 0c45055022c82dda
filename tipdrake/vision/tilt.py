"""Tilt theta about a pivot axis from orientations: logs, tag pose sequences, online tracking.

theta is the component ALONG THE PIVOT AXIS of the rotation vector of the relative rotation
R_rel = R(t) R(rest)^T, with the axis expressed in the same (left) frame as R. It is not the
norm of that rotation: out-of-plane pose noise and the tag's pose ambiguity add rotation
about other axes, and the norm turns them into a biased tilt (a true 2 deg read 3.5 deg in
a rendered test; /work/shared/reference/vision.md). With the camera looking along the pivot
axis the tilt is the tag's in-plane rotation, the best observed of its three angles.

Quaternions are sign-flip safe (q and -q give the same theta). The online `tilt_step` never
invents a sample: a missing or rejected frame is reported as not visible, with the age of
the last good one, and the held theta is only there so outputs stay finite.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from tipdrake.vision import quaternion as quat


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    v = np.asarray(v, dtype=float).reshape(3)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"{name} must be a finite non-zero 3-vector, got {v.tolist()}")
    return v / n


def _checked_quats(quats_wxyz: np.ndarray, name: str) -> np.ndarray:
    q = np.asarray(quats_wxyz, dtype=float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"{name} must have shape (N, 4) (qw, qx, qy, qz), got {q.shape}")
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (norms < 1e-12))
    if bad.size:
        raise ValueError(f"{name}: row {bad[0]} is a zero or non-finite quaternion")
    return q / norms[:, None]


def relative_rotvecs(quats_wxyz: np.ndarray, rest_quat: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of R(t) R(rest)^T, in the frame the orientations are in."""
    q = _checked_quats(quats_wxyz, "quats_wxyz")
    q_rest = quat.normalize(rest_quat)
    return quat.to_rotvec(quat.multiply(q, quat.conjugate(q_rest)))


def theta_about_axis(
    quats_wxyz: np.ndarray, axis_W: np.ndarray, rest_quat: np.ndarray | None = None
) -> np.ndarray:
    """Tilt (N,) rad of an object orientation log q_WO = (qw, qx, qy, qz) about axis_W.

    rest_quat is the orientation at theta = 0 (default: the first sample). Positive theta is
    a right-hand rotation about axis_W (the log format orients the pivot axis that way).
    Sign flips anywhere in the log, or between the log and rest_quat, change nothing.
    Raises ValueError on a malformed array, a zero-length axis or a zero/NaN quaternion row.
    """
    q = _checked_quats(quats_wxyz, "quats_wxyz")
    if len(q) == 0:
        return np.zeros(0)
    axis = _unit(axis_W, "axis_W")
    q_rest = q[0] if rest_quat is None else quat.normalize(np.asarray(rest_quat, dtype=float))
    return relative_rotvecs(q, q_rest) @ axis


def axis_in_camera(axis_W: np.ndarray, R_WC: np.ndarray) -> np.ndarray:
    """The pivot axis expressed in the camera frame, given the camera's orientation in W."""
    return np.asarray(R_WC, dtype=float).T @ _unit(axis_W, "axis_W")


def line_of_sight_angle(axis_C: np.ndarray, p_CT: np.ndarray) -> float:
    """Angle (rad, 0..pi/2) between the pivot axis and the camera's line of sight to the tag.

    Near 0 the tilt is an in-plane rotation of the tag image (well observed). Near pi/2 it is
    an out-of-plane rotation, which a small frontal tag shows only to second order (a true
    5 deg read 8.3 deg): such a rig cannot measure tilt reliably.
    """
    c = abs(float(_unit(axis_C, "axis_C") @ _unit(p_CT, "p_CT")))
    return math.acos(min(1.0, c))


@dataclass(frozen=True)
class TiltAxisEstimate:
    """The rotation axis seen in a sequence of relative rotations."""

    axis: np.ndarray  # unit, oriented like the reference axis (or so that mean theta >= 0)
    angle_to_reference: float  # rad, 0..pi/2 (nan without a reference)
    span: float  # rad, max - min theta about `axis`: the excitation the fit had
    off_axis_rms: float  # rad, RMS scatter perpendicular to `axis`: noise, wobble, ambiguity


def estimate_tilt_axis(
    rotvecs: np.ndarray,
    reference_axis: np.ndarray | None = None,
    min_span: float = math.radians(2.0),
) -> TiltAxisEstimate:
    """Principal axis of relative rotation vectors (N, 3), e.g. `TiltSample.rotvec`s.

    A tilt about a fixed axis a gives r_i = theta_i a + c, where c is the error of the rest
    pose: a frontal tag's out-of-plane ambiguity alone puts 2-3 deg there (seen in rendered
    tests), which would drag an axis fitted through the origin by several degrees. So the
    vectors are centred and a is their dominant principal direction; only the spread of
    theta (a push-retract sweep) carries information about it.
    Raises ValueError if the tilt spans less than min_span (the axis is unobservable).
    """
    r = np.asarray(rotvecs, dtype=float).reshape(-1, 3)
    r = r[np.all(np.isfinite(r), axis=1)]
    if len(r) < 2:
        raise ValueError("estimating the tilt axis needs at least two rotations")
    centred = r - r.mean(axis=0)
    _, eigvecs = np.linalg.eigh(centred.T @ centred)
    axis = eigvecs[:, -1]
    if reference_axis is not None:
        ref = _unit(reference_axis, "reference_axis")
        axis = axis if axis @ ref >= 0 else -axis
        angle = math.acos(min(1.0, float(axis @ ref)))
    else:
        axis = axis if np.sum(r @ axis) >= 0 else -axis
        angle = math.nan
    theta = r @ axis
    span = float(theta.max() - theta.min())
    if span < min_span:
        raise ValueError(
            f"the tilt spans {math.degrees(span):.2f} deg; estimating its axis needs at least "
            f"{math.degrees(min_span):.1f} deg"
        )
    off_axis = centred - np.outer(centred @ axis, axis)
    off_axis_rms = float(np.sqrt(np.mean(np.sum(off_axis**2, axis=1))))
    return TiltAxisEstimate(axis, angle, span, off_axis_rms)


@dataclass(frozen=True)
class TiltTrackerConfig:
    """How `tilt_step` turns tag poses R_CT into theta about the pivot axis axis_C.

    max_rate bounds the physically plausible tilt rate: a quasistatic push tilts by a few
    deg/s and the settle-back after retract stays well under 1 rad/s, so a frame whose theta
    jumps further than max_rate * elapsed + jump_tolerance from the last accepted one is a
    misdetection. The bound grows with the time since the last good frame, so after a long
    gap the tracker re-locks instead of rejecting forever.
    """

    axis_C: np.ndarray  # pivot axis in the camera frame (normalised on use)
    rest_frames: int = 5  # good frames averaged into the rest pose
    rest_tolerance: float = math.radians(0.5)  # rad about the axis; farther rest frames drop
    max_rate: float = 1.0  # rad/s
    jump_tolerance: float = math.radians(1.0)  # rad, allowance on top of max_rate * dt
    max_line_of_sight_angle: float = math.radians(45.0)  # warn above (see line_of_sight_angle)
    rest_R_CT: np.ndarray | None = None  # a known rest pose; skips the rest averaging


@dataclass(frozen=True)
class TiltTrackerState:
    """Everything `tilt_step` remembers between frames (immutable, cheap to copy)."""

    rest_candidates: tuple[np.ndarray, ...] = ()  # quaternions q_CT gathered for the rest
    q_rest: np.ndarray | None = None  # q_CT at theta = 0, once known
    theta: float = math.nan  # last accepted theta, rad
    last_good_t: float = math.nan  # time of the last accepted frame, s
    visible: bool = False  # the latest frame was accepted


@dataclass(frozen=True)
class TiltSample:
    """The tracker's verdict on one frame."""

    t: float
    status: str  # "ok", "rest" (averaged into the rest pose: theta 0), "missing", "outlier"
    visible: bool  # this frame gave an accepted theta
    theta: float  # this frame's theta if visible, else the last accepted one (nan: none yet)
    last_good_t: float  # s, nan before any accepted frame
    age: float  # s since the last accepted frame (inf before any)
    rotvec: np.ndarray | None = field(default=None)  # R_CT R_rest^T as rotation vector, C
    off_axis: float = math.nan  # rad, |rotvec| perpendicular to the pivot axis


def initial_tracker_state(config: TiltTrackerConfig) -> TiltTrackerState:
    if config.rest_frames < 1:
        raise ValueError(f"rest_frames must be >= 1, got {config.rest_frames}")
    _unit(config.axis_C, "axis_C")
    if config.rest_R_CT is None:
        return TiltTrackerState()
    return TiltTrackerState(q_rest=quat.from_matrix(config.rest_R_CT), theta=0.0)


def tilt_step(
    config: TiltTrackerConfig,
    state: TiltTrackerState,
    t: float,
    R_CT: np.ndarray | None,
    p_CT: np.ndarray | None = None,
) -> tuple[TiltTrackerState, TiltSample]:
    """Advance the tracker by one camera frame at time t (s).

    R_CT is the tag pose of this frame, or None when the tag was not detected. p_CT, when
    given, lets the tracker warn once the rest pose is known if the rig views the tilt out of
    plane. Returns the new state and this frame's sample.
    """
    if R_CT is None:
        return _not_accepted(state, t, "missing")
    q = quat.from_matrix(R_CT)
    if state.q_rest is None:
        return _rest_step(config, state, t, q, p_CT)
    axis = _unit(config.axis_C, "axis_C")
    rotvec = quat.to_rotvec(quat.multiply(q, quat.conjugate(state.q_rest)))
    theta = float(rotvec @ axis)
    off_axis = float(np.linalg.norm(rotvec - theta * axis))
    if math.isfinite(state.last_good_t):
        allowed = config.max_rate * max(0.0, t - state.last_good_t) + config.jump_tolerance
        if abs(theta - state.theta) > allowed:
            new_state, sample = _not_accepted(state, t, "outlier")
            return new_state, replace(sample, rotvec=rotvec, off_axis=off_axis)
    new_state = replace(state, theta=theta, last_good_t=t, visible=True)
    return new_state, TiltSample(t, "ok", True, theta, t, 0.0, rotvec, off_axis)


def _not_accepted(
    state: TiltTrackerState, t: float, status: str
) -> tuple[TiltTrackerState, TiltSample]:
    age = t - state.last_good_t if math.isfinite(state.last_good_t) else math.inf
    theta = state.theta if math.isfinite(state.theta) else math.nan
    sample = TiltSample(t, status, False, theta, state.last_good_t, age)
    return replace(state, visible=False), sample


def _rest_step(
    config: TiltTrackerConfig,
    state: TiltTrackerState,
    t: float,
    q: np.ndarray,
    p_CT: np.ndarray | None,
) -> tuple[TiltTrackerState, TiltSample]:
    """Gather rest frames; when enough, keep those near their medoid and average them.

    Frames are compared by their relative rotation ABOUT THE PIVOT AXIS only: that is what
    sets theta's zero, while a frontal tag's out-of-plane angle flips by degrees between
    its two pose solutions and would otherwise make every rest attempt fail.
    """
    candidates = state.rest_candidates + (q,)
    q_rest = None
    if len(candidates) >= config.rest_frames:
        qs = np.array(candidates)
        relative = quat.to_rotvec(quat.multiply(qs[:, None, :], quat.conjugate(qs[None, :, :])))
        spread = np.abs(relative @ _unit(config.axis_C, "axis_C"))
        medoid = int(np.argmin(spread.sum(axis=1)))
        inliers = qs[spread[medoid] <= config.rest_tolerance]
        if len(inliers) * 2 >= len(qs):
            q_rest = quat.average(inliers)
            candidates = ()
            if p_CT is not None:
                _warn_if_out_of_plane(config, p_CT)
        else:  # the object moved while resting, or detections disagree: start over
            candidates = (q,)
    new_state = TiltTrackerState(candidates, q_rest, 0.0, t, True)
    return new_state, TiltSample(t, "rest", True, 0.0, t, 0.0)


def _warn_if_out_of_plane(config: TiltTrackerConfig, p_CT: np.ndarray) -> None:
    angle = line_of_sight_angle(config.axis_C, p_CT)
    if angle > config.max_line_of_sight_angle:
        warnings.warn(
            f"the pivot axis is {math.degrees(angle):.0f} deg from the camera's line of sight "
            "to the tag: the tilt is seen out of plane, where a small tag's pose is ambiguous "
            "(errors of several degrees). Place the camera looking along the pivot axis.",
            stacklevel=3,
        )


class TiltTracker:
    """Stateful convenience around `tilt_step` for offline use and scripts."""

    def __init__(self, config: TiltTrackerConfig):
        self.config = config
        self.state = initial_tracker_state(config)

    def update(
        self, t: float, R_CT: np.ndarray | None, p_CT: np.ndarray | None = None
    ) -> TiltSample:
        """Feed one frame's tag pose (None: not detected); returns its TiltSample."""
        self.state, sample = tilt_step(self.config, self.state, t, R_CT, p_CT)
        return sample
