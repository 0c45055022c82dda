"""Is the object a rigid body tipping about the declared edge? The pivot fit (pure numpy).

The torque model and the kinematic tilt both assume one fixed rotation axis through the
declared pivot. Two things in the log test that, independently of the fit:

- the contact kinematics: while the ball stays on the face, each tag frame gives the face's
  standoff from the pivot, c = rho sin(theta - atan2(x, z)) + k n (tipdrake.estimation.
  tilt). About a fixed pivot c is one constant. About a centre displaced by o from the
  declared pivot, c grows by about o_z theta (o_x only to second order), so the standoff
  of the upper half of the tilt range differs from the lower half's (`drift`), and the
  drift over the tilt between the halves' means is the centre's displacement
  (`centre_shift`): a centre that moves while tipping, or a pivot declared too low or high;
- the logged orientation (quaternion columns), when present: the rotation from rest has an
  axis (compared with the declared one) and a part about the vertical, the yaw, which a
  rigid body on a fixed edge does not have;
- the logged tag position (tag_px, tag_py, tag_pz) with the orientation, when present: a
  body turned by R about a centre c moves a point from p0 to R p0 + (I - R) c, which is
  linear in (p0, c), so the frames locate the rotation centre in the plane across the axis
  (`point`), over the whole range and over each half of it (`point_drift`).

Beyond the documented thresholds each gives a warning; a moving rotation centre also makes
the pivot uncertain by the drift, which estimate.py adds to the interval as a pivot error
source, so that the interval is as wide as the evidence supports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tipdrake.vision.quaternion import conjugate, multiply, to_matrix, to_rotvec

SHIFT_LIMIT = 0.003  # m: a rotation centre this far from the declared pivot is not it
DRIFT_SES = 4.0  # ... and only when the standoff drift is this many standard errors
YAW_LIMIT = np.deg2rad(1.0)  # rad of yaw about the vertical at the top of the range
AXIS_LIMIT = np.deg2rad(5.0)  # rad between the fitted and the declared rotation axis
MIN_FRAMES = 10  # tag frames in each half of the range
POINT_LIMIT = 0.005  # m: a rotation centre this far from the declared pivot is not it
POINT_SES = 4.0  # ... and only when it is this many standard errors away


@dataclass
class EstimateWarning:
    code: str
    message: str

    def to_json(self) -> dict:
        return {"code": self.code, "message": self.message}


@dataclass
class PivotFit:
    """What the log says about the rotation; NaN / None where it cannot tell."""

    standoff: float = float("nan")  # m, the face's standoff over the whole range
    drift: float = float("nan")  # m, upper-half standoff less the lower half's
    drift_se: float = float("nan")
    centre_shift: float = float("nan")  # m, drift per rad of tilt between the halves
    rms: float = float("nan")  # rad, tag frames against the fixed-pivot kinematics
    yaw: float = float("nan")  # rad, about the vertical at the top of the range
    axis: np.ndarray | None = None  # unit rotation axis from the quaternions (W)
    axis_error: float = float("nan")  # rad, between `axis` and the declared axis
    # From the tag's logged position: the rotation centre (W; along the axis, the declared
    # pivot's), its distance from the declared pivot and that distance's standard error,
    # and how far it moves between the lower and the upper half of the range.
    point: np.ndarray | None = None
    point_error: float = float("nan")  # m
    point_se: float = float("nan")  # m
    point_drift: float = float("nan")  # m
    warnings: list[EstimateWarning] = field(default_factory=list)

    def to_json(self) -> dict:
        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return {
            "axis": None if self.axis is None else [float(v) for v in self.axis],
            "axis_error": num(self.axis_error),
            "standoff": num(self.standoff),
            "drift": num(self.drift),
            "drift_se": num(self.drift_se),
            "centre_shift": num(self.centre_shift),
            "rms": num(self.rms),
            "yaw": num(self.yaw),
            "point": None if self.point is None else [float(v) for v in self.point],
            "point_error": num(self.point_error),
            "point_se": num(self.point_se),
            "point_drift": num(self.point_drift),
        }


def fit_pivot(
    y: np.ndarray,
    x: np.ndarray,
    z: np.ndarray,
    n: np.ndarray,
    compliance: float,
    cut: float,
    quat: np.ndarray | None,
    quat_rest: np.ndarray | None,
    declared_axis: np.ndarray,
    tag_p: np.ndarray | None = None,
    declared_point: np.ndarray | None = None,
    push_direction: np.ndarray | None = None,
) -> PivotFit:
    """The pivot fit from the tipping frames: tilts y (zeroed at rest, rad) above `cut`,
    the ball centre (x, z) in {O} and the contact force n at their capture times, the
    fitted contact compliance; and, if logged, the frames' quaternions and the rest's, and
    the tag's positions (W) with the declared pivot point and push direction."""
    out = PivotFit()
    keep = y >= cut
    y, x, z, n = y[keep], x[keep], z[keep], n[keep]
    if len(y) >= 2 * MIN_FRAMES:
        rho = np.hypot(x, z)
        c = rho * np.sin(y - np.arctan2(x, z)) + compliance * n
        mid = 0.5 * (cut + float(np.max(y)))
        lower = y < mid
        low, high = c[lower], c[~lower]
        out.standoff = float(np.median(c))
        out.rms = float(np.sqrt(np.mean(((c - np.median(c)) / rho) ** 2)))
        if min(len(low), len(high)) >= MIN_FRAMES:
            out.drift = float(np.mean(high) - np.mean(low))
            out.drift_se = float(
                np.sqrt(np.var(low, ddof=1) / len(low) + np.var(high, ddof=1) / len(high))
            )
            out.centre_shift = out.drift / float(np.mean(y[~lower]) - np.mean(y[lower]))
            significant = abs(out.drift) > DRIFT_SES * out.drift_se
            if significant and abs(out.centre_shift) > SHIFT_LIMIT:
                out.warnings.append(
                    EstimateWarning(
                        "rotation_centre_moves",
                        f"the face's standoff changes by {1e3 * out.drift:+.2f} mm "
                        f"(+- {1e3 * out.drift_se:.2f}) between the lower and the upper half "
                        f"of the tilt range: the rotation centre lies about "
                        f"{1e3 * abs(out.centre_shift):.0f} mm from the declared pivot (limit "
                        f"{1e3 * SHIFT_LIMIT:.0f} mm), or moves; the interval includes a "
                        "pivot uncertainty of that size",
                    )
                )
    if quat is not None and quat_rest is not None and len(quat) and keep.any():
        _orientation(out, quat[keep], quat_rest, y, declared_axis)
        if tag_p is not None and declared_point is not None and push_direction is not None:
            _rotation_centre(out, quat[keep], quat_rest, tag_p[keep], y, declared_point,
                             push_direction, cut)  # fmt: skip
    return out


def _centre(R: np.ndarray, p: np.ndarray, point: np.ndarray, e: np.ndarray):
    """Least squares of p_i = R_i p0 + (I - R_i) (point + e (u, w)) over the frames: the
    centre's offset (u, w) along the columns of e, its covariance and the residual RMS."""
    eye = np.eye(3)[None]
    A = np.concatenate([R, (eye - R) @ e], axis=2).reshape(-1, 5)
    b = (p - np.einsum("nij,j->ni", eye - R, point)).reshape(-1)
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    resid = b - A @ coef
    s2 = float(resid @ resid) / max(1, len(b) - 5)
    cov = np.linalg.pinv(A.T @ A) * s2
    return coef[3:], cov[3:, 3:]


def _rotation_centre(out, quat, quat_rest, tag_p, y, declared_point, push_direction, cut):
    """Where the body turns about, from the tag's poses: over the whole range and each half."""
    if len(y) < 2 * MIN_FRAMES:
        return
    R = to_matrix(multiply(quat, conjugate(quat_rest)[None, :]))
    u = np.asarray(push_direction, dtype=float)
    e = np.column_stack([u, [0.0, 0.0, 1.0]])  # along the push, and up
    point = np.asarray(declared_point, dtype=float)
    offset, cov = _centre(R, tag_p, point, e)
    out.point = point + e @ offset
    out.point_error = float(np.linalg.norm(offset))
    grad = offset / max(out.point_error, 1e-12)
    out.point_se = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    mid = 0.5 * (cut + float(np.max(y)))
    lower = y < mid
    if min(lower.sum(), (~lower).sum()) >= MIN_FRAMES:
        low, _ = _centre(R[lower], tag_p[lower], point, e)
        high, _ = _centre(R[~lower], tag_p[~lower], point, e)
        out.point_drift = float(np.linalg.norm(high - low))
    if out.point_error > POINT_LIMIT and out.point_error > POINT_SES * out.point_se:
        out.warnings.append(
            EstimateWarning(
                "pivot_point",
                f"the tag's poses put the rotation centre {1e3 * out.point_error:.1f} mm "
                f"(+- {1e3 * out.point_se:.1f}) from the declared pivot (limit "
                f"{1e3 * POINT_LIMIT:.0f} mm): the declared pivot is not the edge it tips "
                "about; the interval includes a pivot uncertainty of that size",
            )
        )


def _orientation(out: PivotFit, quat, quat_rest, y, declared_axis) -> None:
    """Axis and yaw from the rotations of the upper quarter of the range from rest."""
    top = y >= 0.75 * float(np.max(y))
    rel = multiply(quat[top], conjugate(quat_rest)[None, :])
    rotvec = np.mean(to_rotvec(rel), axis=0)
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-6:
        return
    axis = rotvec / angle
    e = np.asarray(declared_axis, dtype=float) / np.linalg.norm(declared_axis)
    horizontal = axis - axis[2] * np.array([0.0, 0.0, 1.0])
    out.axis = axis
    out.axis_error = float(
        np.arccos(np.clip(abs(horizontal @ e) / max(np.linalg.norm(horizontal), 1e-12), 0, 1))
    )
    out.yaw = float(rotvec[2])
    if abs(out.yaw) > YAW_LIMIT:
        out.warnings.append(
            EstimateWarning(
                "yaw",
                f"the object yaws {np.rad2deg(out.yaw):+.2f} deg about the vertical while "
                f"tipping {np.rad2deg(angle):.1f} deg (limit {np.rad2deg(YAW_LIMIT):.0f} deg): "
                "it does not tip about one fixed edge",
            )
        )
    if out.axis_error > AXIS_LIMIT:
        out.warnings.append(
            EstimateWarning(
                "pivot_axis",
                f"the object rotates about an axis {np.rad2deg(out.axis_error):.1f} deg off "
                f"the declared pivot axis (limit {np.rad2deg(AXIS_LIMIT):.0f} deg)",
            )
        )
