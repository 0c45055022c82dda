"""Unit-quaternion helpers (scalar first: w, x, y, z), vectorised over leading axes.

Tilt is measured as a relative rotation, and real pose logs carry quaternions whose sign
flips from frame to frame (q and -q are the same rotation). Every function here is written
so that such flips cannot change a result: relative rotations are put in the w >= 0
hemisphere before their rotation vector is taken, and averages align signs first.
Pure numpy (scipy only for the matrix -> quaternion conversion).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def normalize(q: np.ndarray) -> np.ndarray:
    """q / |q| along the last axis; raises ValueError on a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(n < 1e-12):
        raise ValueError("quaternion of zero norm or with NaN/inf")
    return q / n


def conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (the rotation b first, then a), broadcasting."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def canonical(q: np.ndarray) -> np.ndarray:
    """The representative with w >= 0, i.e. the rotation by an angle in [0, pi]."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0.0, -q, q)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of unit quaternions, shortest rotation (<= pi).

    Uses 2 atan2(|v|, w), exact for small angles, where a tilt measurement lives.
    """
    q = canonical(q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    # angle / s -> 2 / w as s -> 0; w >= 0.5 there, so the fallback is well conditioned.
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0 / np.maximum(q[..., :1], 0.5))
    return v * scale


def from_rotvec(r: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (axis * angle)."""
    r = np.asarray(r, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half) / angle -> 1/2 as angle -> 0.
    k = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half), r * k], axis=-1)


def from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) of rotation matrices (..., 3, 3), canonical (w >= 0)."""
    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    xyzw = Rotation.from_matrix(flat).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    return canonical(wxyz).reshape(R.shape[:-2] + (4,))


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of (not necessarily unit) non-zero quaternions."""
    q = normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def make_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along a sequence (N, 4) so that consecutive quaternions have q_i . q_i-1 >= 0.

    The rotations are unchanged; only the representation becomes continuous, which is what
    plotting, filtering or differencing a quaternion log needs.
    """
    q = np.array(q, dtype=float)
    if len(q) == 0:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return q * flips[:, None]


def average(q: np.ndarray) -> np.ndarray:
    """Mean rotation of a small cluster of quaternions (N, 4), robust to sign flips.

    Signs are aligned to the first sample, then the chordal (normalised arithmetic) mean is
    taken: for a cluster spread by a few degrees it equals the Karcher mean to well below
    the spread squared, and it needs no iteration.
    """
    q = normalize(q)
    aligned = np.where((q @ q[0])[:, None] < 0.0, -q, q)
    return canonical(normalize(aligned.mean(axis=0)))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) of a * b^-1, sign-flip invariant."""
    d = np.abs(np.sum(normalize(a) * normalize(b), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
