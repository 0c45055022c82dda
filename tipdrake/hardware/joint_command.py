"""Safe joint commands for a position-streaming robot: finite, within limits, ramped.

Whatever the controller upstream computes, the robot must only ever receive a command that
is finite, inside the joint limits, within `max_step` of the previous one, and whose step
changes by at most `max_accel dt^2` from reply to reply: so a bad input, a lost packet, a
restart or a fault cannot produce a jump, and the command can always be brought to rest
within the same limits (from any state this module produces). Pure numpy, rad, per joint
(each axis has its own servo).

The state of a streamed command is its last value and its last step (rad per reply: the
per-reply velocity). Steps are counted per reply, not per second of wall time, because the
robot applies one reference per reply: a reply that comes late only slows the motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tipdrake.hardware.irb120_limits import (
    JOINT_LOWER_RAD,
    JOINT_MAX_SPEED_RAD_S,
    JOINT_UPPER_RAD,
)


class InvalidJointTarget(ValueError):
    """The requested target has the wrong size or a NaN/inf: refuse it, hold instead."""


@dataclass(frozen=True)
class RampLimits:
    """The limits of a command streamed once per `dt`, in per-reply form for the ramp."""

    max_step: float  # rad per reply and joint
    max_accel: float  # rad/s^2 per joint
    dt: float  # s: the robot's cycle, one reply each
    max_speed: np.ndarray = field(default_factory=lambda: JOINT_MAX_SPEED_RAD_S)  # rad/s
    lower: np.ndarray = field(default_factory=lambda: JOINT_LOWER_RAD)
    upper: np.ndarray = field(default_factory=lambda: JOINT_UPPER_RAD)

    @property
    def step_limit(self) -> np.ndarray:
        """Largest step per reply and joint: the step limit or the joint speed, if lower."""
        return np.minimum(self.max_step, self.max_speed * self.dt)

    @property
    def step_change_limit(self) -> float:
        """Largest change of the step from one reply to the next (rad)."""
        return self.max_accel * self.dt**2


def validate_joint_target(q: np.ndarray, num_joints: int = 6) -> np.ndarray:
    """Return `q` as a float array, or raise InvalidJointTarget."""
    q = np.asarray(q, dtype=float)
    if q.shape != (num_joints,):
        raise InvalidJointTarget(f"expected {num_joints} joint values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InvalidJointTarget(f"non-finite joint target {q.tolist()}")
    return q


def _fastest_stoppable_step(distance: np.ndarray, step_change: float) -> np.ndarray:
    """The largest step u >= 0 after which the rest of `distance` (>= 0) is exactly enough
    to brake to rest, braking as `brake_joint_command` does (steps u - a, u - 2a, ... down
    to 0, a = step_change: the discrete v^2 / 2a). u plus that braking distance is piecewise
    linear in u; this is its inverse, so the ramp's planned stop and the brake's agree."""
    n = np.floor((np.sqrt(8.0 * distance / step_change + 1.0) - 1.0) / 2.0)
    return distance / (n + 1) + step_change * n / 2


def _inside_limits(q_last: np.ndarray, step: np.ndarray, limits: RampLimits) -> np.ndarray:
    """`q_last + step`, never further outside the joint limits than `q_last` (inside them it
    only trims rounding: the ramp plans every stop inside the limits already)."""
    return np.clip(
        q_last + step, np.minimum(limits.lower, q_last), np.maximum(limits.upper, q_last)
    )


def ramp_joint_command(
    q_last: np.ndarray, step_last: np.ndarray, q_target: np.ndarray, limits: RampLimits
) -> np.ndarray:
    """The next command from `q_last` (moving `step_last` per reply) towards `q_target`
    clamped to the joint limits: the fastest one from which the command can still stop on
    the target, within the step limit and the step-change (acceleration) limit.

    Planning every reply to stop on the target (not to pass it) is what keeps a stop
    reachable from any state: a fault brakes from where the ramp is with the same limits,
    and a target near a joint limit is never overshot into it. When the target jumps back
    inside the braking distance the command brakes as hard as allowed, overshoots and
    returns. A target moving at v is followed about v^2 / 2a behind (one reply behind while
    v per reply is below the step-change limit). `step_last` must be a step this function
    or `brake_joint_command` returned (or zero).
    """
    q_last = np.asarray(q_last, dtype=float)
    q_target = np.clip(validate_joint_target(q_target, len(q_last)), limits.lower, limits.upper)
    to_go = q_target - q_last
    change = limits.step_change_limit
    wanted = np.sign(to_go) * _fastest_stoppable_step(np.abs(to_go), change)
    low = np.maximum(step_last - change, -limits.step_limit)
    high = np.minimum(step_last + change, limits.step_limit)
    return _inside_limits(q_last, np.clip(wanted, low, high), limits)


def brake_joint_command(
    q_last: np.ndarray, step_last: np.ndarray, limits: RampLimits
) -> np.ndarray:
    """The next command of the hardest allowed stop: every step `step_change_limit`
    smaller than the last, down to rest, after which the command stays where it is.

    Braking, not jumping to a measured position, because the robot's servo tracks the
    command: a command that stops within the acceleration limit stops the arm smoothly,
    within v^2 / 2a more (never past a joint limit: the ramp that produced the step had
    planned a stop inside them).
    """
    q_last = np.asarray(q_last, dtype=float)
    change = limits.step_change_limit
    step = step_last - np.clip(step_last, -change, change)
    return _inside_limits(q_last, step, limits)
