"""Quasistatic tipping mechanics about a pivot edge (pure numpy).

The object tips about its far bottom edge, the pivot line through `pivot_point` along the
unit `axis` (oriented so a right-hand rotation by +theta is the tipping sense). The pivot
frame {O} used throughout: origin on the pivot line, y_O = axis, z_O = world up, and
x_O = y_O x z_O, the horizontal direction the finger pushes in. At rest the CoM sits at
x_O = -d (behind the pivot, on the finger's side) and z_O = z_c.

Torque balance about the pivot (paper eq. 2) projected on the axis, the only component the
pivot cannot react:  axis . (p_push x F) = m g (d cos(theta) - z_c sin(theta)).
Only m d and m z_c are identifiable from it; with d known (the planar CoM is given) m and z_c
follow, and the force vanishes at theta* = atan(d / z_c).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

STANDARD_GRAVITY = 9.80665
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class PivotGeometry:
    """Where the object tips: the pivot line and the planar CoM at rest, in W."""

    pivot_point: np.ndarray  # (3,) a point on the pivot line, W, m
    axis: np.ndarray  # (3,) unit, horizontal; +theta about it is the tipping sense
    com_xy: np.ndarray  # (2,) planar CoM projection at rest, W, m
    gravity: float = STANDARD_GRAVITY

    def __post_init__(self) -> None:
        axis = np.asarray(self.axis, dtype=float)
        norm = np.linalg.norm(axis)
        if not np.isfinite(norm) or norm < 1e-9:
            raise ValueError("pivot axis has zero length")
        axis = axis / norm
        if abs(axis[2]) > 1e-3:
            # Tipping about a sloped edge is outside the planar-table method.
            raise ValueError("pivot axis must be horizontal (z component ~0)")
        axis = np.array([axis[0], axis[1], 0.0]) / np.hypot(axis[0], axis[1])
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "pivot_point", np.asarray(self.pivot_point, dtype=float))
        object.__setattr__(self, "com_xy", np.asarray(self.com_xy, dtype=float))

    @cached_property  # the controllers and the safety rules read it every sample
    def push_direction(self) -> np.ndarray:
        """x_O: the horizontal unit vector from the finger's side towards the pivot."""
        x_O = np.cross(self.axis, _UP)
        x_O.setflags(write=False)
        return x_O

    @property
    def d(self) -> float:
        """Horizontal distance from the pivot line to the CoM projection at rest."""
        offset = np.append(self.com_xy - self.pivot_point[:2], 0.0)
        return float(-offset @ self.push_direction)

    @property
    def R_WO(self) -> np.ndarray:
        """Rotation of the pivot frame {O} in W (columns x_O, y_O, z_O)."""
        return np.column_stack([self.push_direction, self.axis, _UP])

    def to_pivot_frame(self, p_W: np.ndarray) -> np.ndarray:
        """Points (..., 3) in W to {O}: (x along the push, y along the axis, z up)."""
        return (np.asarray(p_W) - self.pivot_point) @ self.R_WO


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (..., 3) arrays. np.cross spends most of its time moving
    axes around; on the estimator's hot path that was a tenth of the whole fit."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def pivot_torque(geometry: PivotGeometry, p_W: np.ndarray, F_W: np.ndarray) -> np.ndarray:
    """axis . ((p - p_O) x F): the torque about the pivot axis of forces F applied at p."""
    r = np.asarray(p_W) - geometry.pivot_point
    return cross(r, F_W) @ geometry.axis


def restoring_torque(theta: np.ndarray, mass: float, z_c: float, d: float, g: float):
    """m g (d cos(theta) - z_c sin(theta)): what the finger must supply at tilt theta.

    Equals -axis . (p_c x W) with p_c the CoM rotated by theta about the pivot and
    W = -m g z: positive while the object would fall back, zero at theta*.
    """
    theta = np.asarray(theta)
    return mass * g * (d * np.cos(theta) - z_c * np.sin(theta))


def restoring_torque_3d(
    geometry: PivotGeometry, theta: np.ndarray, mass: float, z_c: float
) -> np.ndarray:
    """The same torque from the full 3-D model: -axis . (R(theta) p_c x m g_vec).

    Kept separate from the closed form so tests can check the planar reduction, and so a
    pivot frame that is not aligned with world x still goes through the general formula.
    """
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    p_c0 = np.append(geometry.com_xy, geometry.pivot_point[2] + z_c) - geometry.pivot_point
    p_c = rotate_about_axis(p_c0, geometry.axis, theta)
    W = np.array([0.0, 0.0, -mass * geometry.gravity])
    return -np.cross(p_c, W) @ geometry.axis


def rotate_about_axis(v: np.ndarray, axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of vector v about unit axis by each angle in theta -> (N, 3)."""
    theta = np.atleast_1d(theta)[:, None]
    v = np.asarray(v, dtype=float)
    k = np.asarray(axis, dtype=float)
    return (
        v * np.cos(theta)
        + cross(k, v) * np.sin(theta)
        + np.outer(1 - np.cos(theta[:, 0]), k) * (k @ v)
    )


def theta_star(d: float, z_c: float) -> float:
    """Toppling angle: the CoM is straight above the pivot."""
    return float(np.arctan2(d, z_c))


def geometric_z_c(d: float, theta_star_rad: float) -> float:
    """CoM height from an observed toppling angle (paper eq. 5)."""
    return float(d / np.tan(theta_star_rad))


def face_tangent(geometry: PivotGeometry, theta: np.ndarray) -> np.ndarray:
    """Unit vector up the pushed face at tilt theta (world up rotated about the axis)."""
    return rotate_about_axis(_UP, geometry.axis, theta)


def tilt_from_contact(x_O: np.ndarray, z_O: np.ndarray, standoff: float) -> np.ndarray:
    """Tilt of a vertical planar face that a ball at (x_O, z_O) touches.

    A planar face at distance `standoff` behind the pivot at rest (face offset plus ball
    radius), rotated by theta about the pivot, touches the ball centre where
    z sin(theta) - x cos(theta) = standoff. Solved in closed form:
    theta = atan2(x, z) + asin(standoff / hypot(x, z)).
    """
    rho = np.hypot(x_O, z_O)
    return np.arctan2(x_O, z_O) + np.arcsin(np.clip(standoff / rho, -1.0, 1.0))


@dataclass(frozen=True)
class OnsetVerdict:
    """Which mode starts first when pushing harder and harder at a given point."""

    feasible: bool
    mode: str  # "tip", "slide" or "impossible"
    f_tip: float  # N, normal force at which tipping starts (inf if never)
    f_slide: float  # N, normal force at which the object slides on the table (inf if never)
    min_push_height: float  # m above the pivot, tipping first (inf if no height works)
    reason: str


def tip_onset_force(
    mass: float, d: float, push_height: float, face_offset: float, mu_finger: float, g: float
) -> float:
    """Normal force at which tipping starts, pushing horizontally at `push_height`.

    At onset the face slides up past the finger, so finger friction pulls the face down by
    mu_finger N; applied at face_offset behind the pivot it opposes the push torque:
    N (h - mu_f w) = m g d.
    """
    lever = push_height - mu_finger * face_offset
    return float(mass * g * d / lever) if lever > 0 else float("inf")


def slide_onset_force(mass: float, mu_table: float, mu_finger: float, g: float) -> float:
    """Normal force at which the object slides: N = mu_t (m g + mu_f N) (finger friction
    presses the object down, raising the table's normal load)."""
    denom = 1.0 - mu_table * mu_finger
    return float(mu_table * mass * g / denom) if denom > 0 else float("inf")


def min_push_height(
    d: float, face_offset: float, mu_table: float, mu_finger: float, margin: float = 1.0
) -> float:
    """Lowest push height (above the pivot) at which margin * F_tip < F_slide; mass-free."""
    if mu_table <= 0:
        return float("inf")
    return float(mu_finger * face_offset + margin * d * (1.0 - mu_table * mu_finger) / mu_table)


def onset_verdict(
    mass: float,
    d: float,
    push_height: float,
    face_offset: float,
    mu_table: float,
    mu_finger: float,
    g: float = STANDARD_GRAVITY,
    force_limit: float = float("inf"),
    margin: float = 1.2,
) -> OnsetVerdict:
    """Feasibility of a tipping experiment: tips first, with `margin` on F_slide / F_tip,
    and below the force the robot may apply. The reason says what to change if not."""
    f_tip = tip_onset_force(mass, d, push_height, face_offset, mu_finger, g)
    f_slide = slide_onset_force(mass, mu_table, mu_finger, g)
    h_min = min_push_height(d, face_offset, mu_table, mu_finger, margin)

    def refuse(mode: str, reason: str) -> OnsetVerdict:
        return OnsetVerdict(False, mode, f_tip, f_slide, h_min, reason)

    if not np.isfinite(f_tip):
        return refuse(
            "impossible",
            f"push height {push_height:.3f} m is too low to tip against finger friction "
            f"(needs > {mu_finger * face_offset:.3f} m)",
        )
    if f_tip * margin >= f_slide:
        return refuse(
            "slide",
            f"object would slide before tipping (F_tip {f_tip:.2f} N x {margin} >= F_slide "
            f"{f_slide:.2f} N); push higher than {h_min:.3f} m above the pivot",
        )
    if f_tip > force_limit:
        return refuse(
            "impossible", f"tipping needs {f_tip:.2f} N, above the force limit {force_limit:.2f} N"
        )
    return OnsetVerdict(True, "tip", f_tip, f_slide, h_min, "tips before sliding")
