"""The ramped joint command (joint_command.py): pure numpy, checked reply by reply."""

import math

import numpy as np
import pytest

from tipdrake.hardware.irb120_limits import JOINT_MAX_SPEED_RAD_S, JOINT_UPPER_RAD
from tipdrake.hardware.joint_command import (
    InvalidJointTarget,
    RampLimits,
    brake_joint_command,
    ramp_joint_command,
)

LIMITS = RampLimits(max_step=0.004, max_accel=10.0, dt=0.004)
A = LIMITS.step_change_limit  # 1.6e-4 rad per reply, per reply
U = 0.004
TOL = 1e-12
Q0 = np.array([0.0, 0.1, -0.1, 0.0, 0.5, 0.0])


def follow(q, step, targets, limits=LIMITS):
    """Commands (including the start) from (q, step) ramping towards each target in turn."""
    out = [np.array(q, dtype=float)]
    for target in targets:
        q_next = ramp_joint_command(out[-1], step, target, limits)
        step = q_next - out[-1]
        out.append(q_next)
    return np.array(out)


def assert_within_limits(commands, limits=LIMITS):
    steps = np.diff(commands, axis=0)
    assert np.all(np.abs(steps) <= limits.step_limit + TOL)
    assert np.all(np.abs(np.diff(steps, axis=0)) <= limits.step_change_limit + TOL)
    assert np.all(commands <= limits.upper) and np.all(commands >= limits.lower)


def test_a_far_target_is_ramped_in_speed_cruised_and_stopped_on_exactly():
    target = Q0 + np.radians(10.0) * np.array([1, -1, 1, 0, -1, 0.01])
    commands = follow(Q0, np.zeros(6), [target] * 200)
    assert_within_limits(commands)
    steps = np.diff(commands, axis=0)
    np.testing.assert_allclose(steps[0], A * np.sign(target - Q0), atol=1e-15)  # not a jump
    assert np.abs(steps[:, 0]).max() == pytest.approx(U)  # cruises at the step limit
    np.testing.assert_allclose(commands[-1], target, atol=TOL)
    np.testing.assert_array_equal(steps[-10:], 0.0)  # at rest on it
    # it never passes the target: every joint moves one way only
    assert np.all(steps * np.sign(target - Q0) >= -TOL)


def test_brake_from_full_speed_stops_within_v2_over_2a_and_stays():
    step = np.array([U, -U, U / 2, 0.0, A / 3, -3 * A])
    q = [Q0.copy()]
    for _ in range(60):
        q_next = brake_joint_command(q[-1], step, LIMITS)
        step = q_next - q[-1]
        q.append(q_next)
    q = np.array(q)
    steps = np.diff(q, axis=0)
    assert np.all(np.abs(np.diff(steps, axis=0)) <= A + TOL)
    np.testing.assert_array_equal(steps[-20:], 0.0)
    v = np.array([U, U, U / 2, 0.0, A / 3, 3 * A]) / LIMITS.dt
    assert np.all(np.abs(q[-1] - Q0) <= v**2 / (2 * LIMITS.max_accel) + TOL)
    assert abs(q[-1][0] - Q0[0]) > 0.9 * (U / LIMITS.dt) ** 2 / (2 * LIMITS.max_accel)


def test_ramp_and_brake_agree_on_where_the_stop_is():
    """A ramp coming to rest on a target passes through states from which the brake stops
    on that same target: so a fault mid-ramp never stops beyond where the ramp would."""
    target = Q0 + 0.1
    commands = follow(Q0, np.zeros(6), [target] * 60)
    for k in range(1, 60):  # a fault after every reply of the ramp in turn
        q, step = commands[k], commands[k] - commands[k - 1]
        for _ in range(30):
            q_next = brake_joint_command(q, step, LIMITS)
            q, step = q_next, q_next - q
        np.testing.assert_array_equal(step, 0.0)
        assert np.all(q - Q0 <= 0.1 + TOL)


def test_a_target_that_jumps_back_inside_the_braking_distance_is_overshot_then_reached():
    commands = follow(Q0, np.zeros(6), [Q0 + 1.0] * 40)
    step = commands[-1] - commands[-2]
    assert np.abs(step).max() == pytest.approx(U)
    here = commands[-1]
    back = follow(here, step, [here] * 200)
    assert_within_limits(np.concatenate([commands, back[1:]]))
    overshoot = (back - here).max()
    assert 0.0 < overshoot <= (U / LIMITS.dt) ** 2 / (2 * LIMITS.max_accel) + TOL
    np.testing.assert_allclose(back[-1], here, atol=TOL)


def test_a_target_beyond_a_joint_limit_stops_on_the_limit_without_passing_it():
    start = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # joint 3's upper limit is 1.22173
    commands = follow(start, np.zeros(6), [np.array([0, 0, 2.0, 0, 0, 0])] * 200)
    assert_within_limits(commands)
    assert commands[-1][2] == pytest.approx(JOINT_UPPER_RAD[2], abs=TOL)
    assert commands[:, 2].max() <= JOINT_UPPER_RAD[2]


def test_targets_that_jump_about_keep_every_limit():
    rng = np.random.default_rng(7)
    low, high = (
        np.array([-2.9, -2.0, -2.0, -2.8, -2.1, -7.0]),
        np.array([2.9, 2.0, 1.3, 2.8, 2.1, 7]),
    )
    targets = []
    for _ in range(40):  # a new target every 1..30 replies, some beyond the joint limits
        targets += [rng.uniform(low, high)] * int(rng.integers(1, 30))
    start = np.array([0.0, 0.0, 1.2, 0.0, 2.0, 0.0])  # near two limits
    assert_within_limits(follow(start, np.zeros(6), targets))


def test_a_joint_speed_below_the_step_limit_bounds_the_step():
    slow = RampLimits(max_step=1.0, max_accel=1000.0, dt=0.004)
    np.testing.assert_allclose(slow.step_limit, JOINT_MAX_SPEED_RAD_S * 0.004)
    commands = follow(np.zeros(6), np.zeros(6), [np.full(6, 0.5)] * 100, slow)
    assert_within_limits(commands, slow)
    assert np.abs(np.diff(commands, axis=0)).max(axis=0) == pytest.approx(slow.step_limit)


@pytest.mark.parametrize(
    "bad", [np.array([0, 0, math.nan, 0, 0, 0]), np.full(6, math.inf), np.zeros(5)]
)
def test_a_non_finite_or_mis_sized_target_is_refused(bad):
    with pytest.raises(InvalidJointTarget):
        ramp_joint_command(np.zeros(6), np.zeros(6), bad, LIMITS)
