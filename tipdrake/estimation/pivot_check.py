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
  rigid body on a fixed edge does not have.

Beyond the documented thresholds each gives a warning; a moving rotation centre also makes
the pivot uncertain by the drift, which estimate.py adds to the interval as a pivot error
source, so that the interval is as wide as the evidence supports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tipdrake.vision.quaternion import conjugate, multiply, to_rotvec

SHIFT_LIMIT = 0.003  # m: a rotation centre this far from the declared pivot is not it
DRIFT_SES = 4.0  # ... and only when the standoff drift is this many standard errors
YAW_LIMIT = np.deg2rad(1.0)  # rad of yaw about the vertical at the top of the range
AXIS_LIMIT = np.deg2rad(5.0)  # rad between the fitted and the declared rotation axis
MIN_FRAMES = 10  # tag frames in each half of the range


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
) -> PivotFit:
    """The pivot fit from the tipping frames: tilts y (zeroed at rest, rad) above `cut`,
    the ball centre (x, z) in {O} and the contact force n at their capture times, the
    fitted contact compliance; and, if logged, the frames' quaternions and the rest's."""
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
    return out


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
