"""Safe joint commands for a position-streaming robot: finite, within limits, ramped.

Whatever the controller upstream computes, the robot must only ever receive a command that
is finite, inside the joint limits and within `max_step` of the previous one, and whose
velocity changes by at most `max_accel` from reply to reply: so a bad input, a lost packet,
a restart or a fault cannot produce a jump, and the command can always be brought to rest
within the same limits (from any state this module produces). Pure numpy, rad, per joint
(each axis has its own servo).

The state of a streamed command is its last value and its velocity over the last reply (its
step divided by the robot time that reply covers). The step limit binds every reply: the
robot applies one reference per reply. Speed and acceleration are in robot time, so a reply
that covers a longer robot cycle may change the velocity by as much as that time allows,
never by more than the step limit (the caller decides what time a reply covers).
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
    """The limits of a streamed joint command."""

    max_step: float  # rad per reply and joint
    max_accel: float  # rad/s^2 per joint
    max_speed: np.ndarray = field(default_factory=lambda: JOINT_MAX_SPEED_RAD_S)  # rad/s
    lower: np.ndarray = field(default_factory=lambda: JOINT_LOWER_RAD)
    upper: np.ndarray = field(default_factory=lambda: JOINT_UPPER_RAD)

    def speed_limit(self, dt: float) -> np.ndarray:
        """Largest speed (rad/s, per joint) over a reply covering `dt`: the joint speed or
        the step limit spread over dt, whichever is lower."""
        return np.minimum(self.max_speed, self.max_step / dt)


def validate_joint_target(q: np.ndarray, num_joints: int = 6) -> np.ndarray:
    """Return `q` as a float array, or raise InvalidJointTarget."""
    q = np.asarray(q, dtype=float)
    if q.shape != (num_joints,):
        raise InvalidJointTarget(f"expected {num_joints} joint values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InvalidJointTarget(f"non-finite joint target {q.tolist()}")
    return q


def _stoppable_speed(distance: np.ndarray, dt: float, accel: float) -> np.ndarray:
    """The largest speed v >= 0 at which, after moving v dt, the rest of `distance` (>= 0)
    is still enough to stop braking at `accel`: v dt + v^2 / 2a = distance.

    The continuous v^2 / 2a bounds the braking distance whatever the later replies' times
    (braking by a dt_k at each reply covers a right Riemann sum of the falling speed, which
    is below the integral), so a stop planned this way is never overrun by the brake."""
    return 2.0 * distance / (dt + np.sqrt(dt * dt + 2.0 * distance / accel))


def _limited_step(
    q_last: np.ndarray, speed: np.ndarray, dt: float, limits: RampLimits
) -> np.ndarray:
    """`q_last` moved at `speed` for `dt`, within the speed limit over dt (the step limit
    wins over the acceleration limit: it binds every reply) and never further outside the
    joint limits than `q_last` (inside them that only trims rounding: every stop is planned
    inside the limits already)."""
    v_max = limits.speed_limit(dt)
    q_next = q_last + np.clip(speed, -v_max, v_max) * dt
    return np.clip(q_next, np.minimum(limits.lower, q_last), np.maximum(limits.upper, q_last))


def ramp_joint_command(
    q_last: np.ndarray,
    v_last: np.ndarray,
    q_target: np.ndarray,
    dt: float,
    limits: RampLimits,
) -> np.ndarray:
    """The next command from `q_last`, moving at `v_last` (rad/s: the last reply's step over
    its time), towards `q_target` clamped to the joint limits, for a reply that covers `dt`
    of robot time (s, > 0): the fastest one from which the command can still stop on the
    target, with its speed changed by at most `max_accel dt` and its step within the limits.

    Planning every reply to stop on the target (not to pass it) is what keeps a stop
    reachable from any state: a fault brakes from where the ramp is with the same limits,
    and a target near a joint limit is never overshot into it. When the target jumps back
    inside the braking distance the command brakes as hard as allowed, overshoots and
    returns. A target moving at v is followed about v^2 / 2a behind, plus the reply it
    takes.
    """
    q_last = np.asarray(q_last, dtype=float)
    q_target = np.clip(validate_joint_target(q_target, len(q_last)), limits.lower, limits.upper)
    to_go = q_target - q_last
    wanted = np.sign(to_go) * _stoppable_speed(np.abs(to_go), dt, limits.max_accel)
    change = limits.max_accel * dt
    return _limited_step(q_last, np.clip(wanted, v_last - change, v_last + change), dt, limits)


def brake_joint_command(
    q_last: np.ndarray, v_last: np.ndarray, dt: float, limits: RampLimits
) -> np.ndarray:
    """The next command of the hardest allowed stop: the speed `max_accel dt` lower than
    the last, down to rest, after which the command stays where it is.

    Braking, not jumping to a measured position, because the robot's servo tracks the
    command: a command that stops within the acceleration limit stops the arm smoothly,
    within v^2 / 2a more (never past a joint limit: the ramp that produced the speed had
    planned a stop inside them).
    """
    q_last = np.asarray(q_last, dtype=float)
    change = limits.max_accel * dt
    return _limited_step(q_last, v_last - np.clip(v_last, -change, change), dt, limits)
