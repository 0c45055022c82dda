"""The MPC's cycle budget: the closed-form retract prediction and the dwell at the top it
affords."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tipdrake.control.cycle_budget import (
    constant_cycle,
    deadline,
    retract_time,
    top_dwell,
    travel_time,
)
from tipdrake.control.mpc_speed import ForceModel, SpeedLimits
from tipdrake.control.push_logic import FREE_MARGIN, Phase, PushConfig, PushLogic, PushState

LIMITS = SpeedLimits()
NO_MODEL = ForceModel(1.0, 1.0, 1.0, False)
DT = 0.004  # s, the diffik period the closed loop steps the logic at


def _step(logic: PushLogic, st: PushState, t: float, theta: float, **flags):
    return logic.step(
        st,
        t,
        DT,
        contact=True,
        retract=flags.get("retract", True),
        abort=flags.get("abort", False),
        theta=theta,
        model=NO_MODEL,
        f_safe=1.0,
    )


def _rollout(lever: float, theta0: float, s_contact: float, end: float) -> float:
    """Duration of the push logic's retract from rest at theta0 with a deadline `end` s
    after the trigger, on rigid contact kinematics (the tilt falls by 1/lever per m of
    retract)."""
    logic = PushLogic(PushConfig(limits=LIMITS), 1.0 / lever)
    s0 = s_contact + theta0 * lever
    st = PushState(phase=Phase.RETRACT, s=s0, s_contact=s_contact, t_contact=0.0)
    st.deadline = end
    t = 0.0
    while st.phase == Phase.RETRACT and t < 60.0:
        _step(logic, st, t, max(0.0, theta0 - (s0 - st.s) / lever))
        t += DT
    return t


def _push_then_retract(logic: PushLogic, lever: float, theta0: float, abort_after: float = 0):
    """From a push at v_min triggered at theta0 to the end of the retract: (theta, v) rows
    and the final state; `abort_after` s after the push reversed, a safety abort."""
    s_contact = 0.01
    s0 = s_contact + theta0 * lever
    st = PushState(phase=Phase.PUSH, s=s0, v=LIMITS.v_min, s_contact=s_contact, t_contact=0.0)
    st.theta_lp = theta0
    t, rows, reversed_at = 2.0, [], math.inf
    while st.phase in (Phase.PUSH, Phase.RETRACT) and t < 30.0:
        theta = max(0.0, theta0 - (s0 - st.s) / lever)
        abort = bool(abort_after) and t >= reversed_at + abort_after
        _step(logic, st, t, theta, abort=abort)
        if st.v <= 0.0 and math.isinf(reversed_at):
            reversed_at = t
        rows.append((theta, st.v))
        t += DT
    return np.array(rows).T, st


def test_travel_time_of_trapezoid_and_triangle_profiles():
    # 0 -> 0.01 m/s at 0.05 m/s^2 covers 1 mm in 0.2 s; then 4 mm at cruise; then brake.
    assert travel_time(0.006, 0.0, 0.01, 0.05, v_end=0.0) == pytest.approx(0.2 + 0.4 + 0.2)
    # Too short to reach the cruise speed: a triangle, symmetric.
    assert travel_time(0.001, 0.0, 0.01, 0.05, v_end=0.0) == pytest.approx(2 * math.sqrt(0.02))
    # Speeding up all the way, no end speed asked.
    assert travel_time(0.001, 0.0, 0.01, 0.05) == pytest.approx(math.sqrt(0.04))
    assert travel_time(0.0, 0.0, 0.01, 0.05) == 0.0


@pytest.mark.parametrize("lever, tilt_deg", [(0.17, 5.6), (0.28, 6.3), (0.28, 15.7), (0.45, 5.2)])
def test_retract_prediction_matches_the_push_logic(lever, tilt_deg):
    theta0, s_contact = math.radians(tilt_deg), 0.01
    predicted = retract_time(
        LIMITS, theta0, s_contact + theta0 * lever, s_contact - FREE_MARGIN, 1.0 / lever
    )
    # No deadline (-inf): no dwell, the retract at its default speeds.
    assert predicted == pytest.approx(_rollout(lever, theta0, s_contact, -math.inf), abs=0.03)


def test_the_dwell_spends_the_budget_and_no_more():
    """With time to spare the longest dwell; with none, none; in between, as long as the
    rest of the retract still fits, which ends it at the deadline."""
    lever, theta, s_contact = 0.28, math.radians(6.3), 0.01
    s, g = s_contact + theta * lever, 1.0 / lever
    default = retract_time(LIMITS, theta, s, s_contact - FREE_MARGIN, g)
    longest = default + LIMITS.top_dwell_s
    assert _rollout(lever, theta, s_contact, math.inf) == pytest.approx(longest, abs=0.03)
    assert _rollout(lever, theta, s_contact, default - 0.05) == pytest.approx(default, abs=0.03)
    end = 0.5 * (default + longest)
    assert _rollout(lever, theta, s_contact, end) == pytest.approx(end, abs=0.03)
    # The deadline: cycle_budget of the constant speed's cycle after contact.
    budget = deadline(LIMITS, s, s_contact, 1.0, 0.005)
    cycle = constant_cycle(s, s_contact, 0.005, LIMITS.a_max)
    assert budget == pytest.approx(1.0 + LIMITS.cycle_budget * cycle)
    # Unusable inputs: no dwell, no exception.
    assert deadline(LIMITS, s, s_contact, math.nan, 0.005) == -math.inf
    assert top_dwell(LIMITS, theta, s, s_contact, g, math.nan) == 0.0
    assert top_dwell(LIMITS, math.nan, s, s_contact, g, 10.0) == 0.0


@pytest.mark.parametrize("s_trigger", [0.027, 0.085])
def test_constant_cycle_prediction_matches_the_constant_push_logic(s_trigger):
    """From where the constant-speed push reversed, the prediction is that controller's
    cycle: contact to back at the start, with its braking, reversal and stop."""
    speed, s_contact = 0.005, 0.01
    logic = PushLogic(PushConfig(controller="constant", speed=speed, limits=LIMITS), 4.0)
    st = PushState(phase=Phase.PUSH, s=s_contact, v=speed, s_contact=s_contact, t_contact=0.0)
    t, s_max = 0.0, 0.0
    while st.phase in (Phase.PUSH, Phase.RETRACT) and t < 60.0:
        _step(logic, st, t, 0.0, retract=st.s >= s_trigger)
        s_max = max(s_max, st.s)
        t += DT
    assert st.phase == Phase.HOLD
    predicted = constant_cycle(s_max, s_contact, speed, LIMITS.a_max)
    assert st.t_home - st.t_contact == pytest.approx(predicted, abs=2 * DT)


def test_the_trigger_brings_a_dwell_where_the_push_reversed_then_the_retract_speeds_up():
    """Triggered early in a long push, the finger brakes, dwells (holds still) for top_dwell_s
    at the top tilt, then retracts at the cap; the constant controller never dwells."""
    lever, theta0 = 0.28, math.radians(8.0)
    logic = PushLogic(PushConfig(limits=LIMITS), 1.0 / lever)
    (theta, v), st = _push_then_retract(logic, lever, theta0)
    assert math.isfinite(st.deadline)
    held = (v == 0.0) & (theta > 0.0)  # (not the stop at the start point)
    assert held.sum() * DT == pytest.approx(LIMITS.top_dwell_s, abs=2 * DT)
    assert theta[held].min() >= theta.max() - 1e-4  # at the top tilt itself
    middle = (theta < theta.max() - math.radians(1.0)) & (theta > LIMITS.settle_tilt)
    assert (-v[middle]).max() == pytest.approx(LIMITS.speed_cap(1.0 / lever))

    constant = PushLogic(PushConfig(controller="constant", limits=LIMITS), 1.0 / lever)
    (theta, v), st = _push_then_retract(constant, lever, theta0)
    assert st.deadline == -math.inf and np.count_nonzero((v == 0.0) & (theta > 0.0)) <= 1


def test_a_safety_abort_ends_the_dwell_at_once():
    lever, theta0 = 0.28, math.radians(8.0)
    logic = PushLogic(PushConfig(limits=LIMITS), 1.0 / lever)
    (theta, v), st = _push_then_retract(logic, lever, theta0, abort_after=0.1)
    held = np.count_nonzero((v == 0.0) & (theta > 0.0)) * DT
    assert 0.1 - 2 * DT <= held <= 0.1 + 2 * DT
