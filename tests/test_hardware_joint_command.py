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

DT = 0.004
LIMITS = RampLimits(max_step=0.004, max_accel=10.0)
A = LIMITS.max_accel * DT**2  # 1.6e-4 rad: the largest change of step at 4 ms replies
U = 0.004
TOL = 1e-12
Q0 = np.array([0.0, 0.1, -0.1, 0.0, 0.5, 0.0])


def follow(q, targets, limits=LIMITS, dts=None):
    """Commands (the start included) from q at rest, ramping towards each target in turn;
    reply k covers dts[k] of robot time (DT by default)."""
    out, v = [np.array(q, dtype=float)], np.zeros(6)
    for k, target in enumerate(targets):
        dt = DT if dts is None else dts[k]
        q_next = ramp_joint_command(out[-1], v, target, dt, limits)
        v = (q_next - out[-1]) / dt
        out.append(q_next)
    return np.array(out)


def brake(q, v, replies, dt=DT):
    out = [np.array(q, dtype=float)]
    for _ in range(replies):
        q_next = brake_joint_command(out[-1], v, dt, LIMITS)
        v = (q_next - out[-1]) / dt
        out.append(q_next)
    return np.array(out)


def assert_within_limits(commands, limits=LIMITS):
    steps = np.diff(commands, axis=0)
    assert np.all(np.abs(steps) <= np.minimum(limits.max_step, limits.max_speed * DT) + TOL)
    assert np.all(np.abs(np.diff(steps, axis=0)) <= limits.max_accel * DT**2 + TOL)
    assert np.all(commands <= limits.upper) and np.all(commands >= limits.lower)


def test_a_far_target_is_ramped_in_speed_cruised_and_stopped_on_exactly():
    target = Q0 + np.radians(10.0) * np.array([1, -1, 1, 0, -1, 0.01])
    commands = follow(Q0, [target] * 200)
    assert_within_limits(commands)
    steps = np.diff(commands, axis=0)
    np.testing.assert_allclose(steps[0], A * np.sign(target - Q0), atol=1e-15)  # not a jump
    assert np.abs(steps[:, 0]).max() == pytest.approx(U)  # cruises at the step limit
    np.testing.assert_array_equal(commands[-1], target)
    np.testing.assert_array_equal(steps[-10:], 0.0)  # at rest on it
    # it never passes the target: every joint moves one way only
    assert np.all(steps * np.sign(target - Q0) >= -TOL)


def test_brake_from_full_speed_stops_within_v2_over_2a_and_stays():
    v = np.array([1.0, -1.0, 0.5, 0.0, 0.01, -0.1])  # rad/s
    q = brake(Q0, v, 60)
    steps = np.diff(q, axis=0)
    assert np.all(np.abs(np.diff(steps, axis=0)) <= A + TOL)
    np.testing.assert_array_equal(steps[-20:], 0.0)
    travel = np.abs(q[-1] - Q0)
    assert np.all(travel <= v**2 / (2 * LIMITS.max_accel) + TOL)
    assert travel[0] > 0.9 * 1.0**2 / (2 * LIMITS.max_accel)


def test_a_fault_anywhere_in_a_ramp_stops_short_of_its_target():
    """The ramp plans each reply so that braking from it stops on the target at the latest:
    a fault mid-ramp never stops beyond where the ramp would, whatever the replies' times."""
    target = Q0 + 0.1
    commands = follow(Q0, [target] * 80)
    for k in range(1, 80):
        v = (commands[k] - commands[k - 1]) / DT
        for dt in (DT, 3 * DT, 0.02):
            q = brake(commands[k], v, 60, dt)
            np.testing.assert_array_equal(q[-1], q[-2])  # at rest
            assert np.all(q[-1] - Q0 <= 0.1 + TOL)


def test_a_target_that_jumps_back_inside_the_braking_distance_is_overshot_then_reached():
    commands = follow(Q0, [Q0 + 1.0] * 40)
    v = (commands[-1] - commands[-2]) / DT
    assert np.abs(v).max() == pytest.approx(U / DT)
    here = commands[-1]
    back = [here]
    for _ in range(200):
        q_next = ramp_joint_command(back[-1], v, here, DT, LIMITS)
        v = (q_next - back[-1]) / DT
        back.append(q_next)
    back = np.array(back)
    assert_within_limits(np.concatenate([commands, back[1:]]))
    overshoot = (back - here).max()
    assert 0.0 < overshoot <= (U / DT) ** 2 / (2 * LIMITS.max_accel) + TOL
    np.testing.assert_allclose(back[-1], here, atol=TOL)


def test_a_target_beyond_a_joint_limit_stops_on_the_limit_without_passing_it():
    start = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])  # joint 3's upper limit is 1.22173
    commands = follow(start, [np.array([0, 0, 2.0, 0, 0, 0])] * 200)
    assert_within_limits(commands)
    assert commands[-1][2] == pytest.approx(JOINT_UPPER_RAD[2], abs=TOL)
    assert commands[:, 2].max() <= JOINT_UPPER_RAD[2]


def test_targets_that_jump_about_keep_every_limit():
    rng = np.random.default_rng(7)
    low = np.array([-2.9, -2.0, -2.0, -2.8, -2.1, -7.0])
    high = np.array([2.9, 2.0, 1.3, 2.8, 2.1, 7.0])
    targets = []
    for _ in range(40):  # a new target every 1..30 replies, some beyond the joint limits
        targets += [rng.uniform(low, high)] * int(rng.integers(1, 30))
    start = np.array([0.0, 0.0, 1.2, 0.0, 2.0, 0.0])  # near two limits
    assert_within_limits(follow(start, targets))


def test_late_replies_change_the_speed_as_their_time_allows_and_never_step_further():
    """A reply covering 3 cycles (2 robot messages lost) may change the speed by three
    cycles' worth, in robot time; no reply steps further than the step limit, which wins
    over the acceleration limit (at 50 ms replies it caps the speed at 0.08 rad/s)."""
    dts = np.array([DT] * 3 + [3 * DT] + [DT] * 20 + [0.05] * 5 + [DT] * 400)
    commands = follow(Q0, [Q0 + 1.0] * len(dts), dts=dts)
    steps = np.diff(commands, axis=0)
    assert np.abs(steps).max() <= U + TOL
    v = steps / dts[:, None]
    capped = np.isclose(np.abs(steps[1:]), U, rtol=0, atol=TOL)
    within = np.abs(np.diff(v, axis=0)) <= LIMITS.max_accel * dts[1:, None] + 1e-9
    assert np.all(within | capped)
    assert not capped[2].any()  # the late reply: three cycles' worth of speed change
    assert v[3, 0] == pytest.approx(v[2, 0] + LIMITS.max_accel * 3 * DT)
    np.testing.assert_allclose(np.abs(v[24:29]), U / 0.05)  # the step limit binds
    np.testing.assert_allclose(commands[-1], Q0 + 1.0, atol=TOL)


def test_a_joint_speed_below_the_step_limit_bounds_the_step():
    fast = RampLimits(max_step=1.0, max_accel=1000.0)
    np.testing.assert_allclose(fast.speed_limit(DT), JOINT_MAX_SPEED_RAD_S)
    commands = follow(np.zeros(6), [np.full(6, 0.5)] * 100, fast)
    assert np.abs(np.diff(commands, axis=0)).max(axis=0) == pytest.approx(
        JOINT_MAX_SPEED_RAD_S * DT
    )


@pytest.mark.parametrize(
    "bad", [np.array([0, 0, math.nan, 0, 0, 0]), np.full(6, math.inf), np.zeros(5)]
)
def test_a_non_finite_or_mis_sized_target_is_refused(bad):
    with pytest.raises(InvalidJointTarget):
        ramp_joint_command(np.zeros(6), np.zeros(6), bad, DT, LIMITS)
