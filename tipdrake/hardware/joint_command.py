"""Safe joint targets for a position-streaming robot: finite, within limits, small steps.

Whatever the controller upstream computes, the robot must only ever receive a target that is
finite, inside the joint limits and within `max_step` of the previous one (so a bad input, a
lost packet or a restart cannot produce a jump). Pure numpy, rad.
"""

from __future__ import annotations

import numpy as np

from tipdrake.hardware.irb120_limits import JOINT_LOWER_RAD, JOINT_UPPER_RAD


class InvalidJointTarget(ValueError):
    """The requested target has the wrong size or a NaN/inf: refuse it, hold instead."""


def validate_joint_target(q: np.ndarray, num_joints: int = 6) -> np.ndarray:
    """Return `q` as a float array, or raise InvalidJointTarget."""
    q = np.asarray(q, dtype=float)
    if q.shape != (num_joints,):
        raise InvalidJointTarget(f"expected {num_joints} joint values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InvalidJointTarget(f"non-finite joint target {q.tolist()}")
    return q


def limit_joint_step(
    q_target: np.ndarray,
    q_base: np.ndarray,
    max_step: float,
    lower: np.ndarray = JOINT_LOWER_RAD,
    upper: np.ndarray = JOINT_UPPER_RAD,
) -> np.ndarray:
    """Move from `q_base` towards `q_target` clamped to [lower, upper], at most `max_step`.

    The target is clamped first and the step clipped per joint after (each axis has its own
    servo), so no command ever steps further than `max_step`. Starting from a measured
    position, which the controller keeps inside its limits, the result is inside them too.
    """
    q_target = np.clip(validate_joint_target(q_target, len(q_base)), lower, upper)
    return q_base + np.clip(q_target - q_base, -max_step, max_step)
