"""The MPC's cycle budget: the closed-form retract prediction and the slow top it affords."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tipdrake.control.cycle_budget import (
    can_stay_slow,
    constant_cycle,
    deadline,
    retract_time,
    travel_time,
)
from tipdrake.control.mpc_speed import ForceModel, SpeedLimits
from tipdrake.control.push_logic import FREE_MARGIN, Phase, PushConfig, PushLogic, PushState

LIMITS = SpeedLimits()
NO_MODEL = ForceModel(1.0, 1.0, 1.0, False)
DT = 0.004  # s, the diffik period the closed loop steps the logic at


def _step(logic: PushLogic, st: PushState, t: float, theta: float, retract: bool = True):
    return logic.step(
        st,
        t,
        DT,
        contact=True,
        retract=retract,
        abort=False,
        theta=theta,
        model=NO_MODEL,
        f_safe=1.0,
    )


def _rollout(lever: float, theta0: float, s_contact: float, band: float, end: float) -> float:
    """Duration of the push logic's retract from rest at theta0 with a slow top of at most
    `band` and a deadline `end` s after the trigger, on rigid contact kinematics (the tilt
    falls by 1/lever per m of retract)."""
    logic = PushLogic(PushConfig(limits=LIMITS), 1.0 / lever)
    s0 = s_contact + theta0 * lever
    st = PushState(phase=Phase.RETRACT, s=s0, s_contact=s_contact, t_contact=0.0)
    st.top_tilt, st.deadline = theta0 - band, end
    t = 0.0
    while st.phase == Phase.RETRACT and t < 60.0:
        _step(logic, st, t, max(0.0, theta0 - (s0 - st.s) / lever))
        t += DT
    return t


def test_travel_time_of_trapezoid_and_triangle_profiles():
    # 0 -> 0.01 m/s at 0.05 m/s^2 covers 1 mm in 0.2 s; then 4 mm at cruise; then brake.
    assert travel_time(0.006, 0.0, 0.01, 0.05, v_end=0.0) == pytest.approx(0.2 + 0.4 + 0.2)
    # Too short to reach the cruise speed: a triangle, symmetric.
    assert travel_time(0.001, 0.0, 0.01, 0.05, v_end=0.0) == pytest.approx(2 * math.sqrt(0.02))
    # Speeding up all the way, no end speed asked.
    assert travel_time(0.001, 0.0, 0.01, 0.05) == pytest.approx(math.sqrt(0.04))
    assert travel_time(0.0, 0.0, 0.01, 0.05) == 0.0


@pytest.mark.parametrize("lever, tilt_deg", [(0.17, 5.6), (0.28, 6.3), (0.28, 15.7), (0.45, 5.2)])
@pytest.mark.parametrize("band_deg", [0.0, 0.5, 1.0])
def test_retract_prediction_matches_the_push_logic(lever, tilt_deg, band_deg):
    theta0, band, s_contact = math.radians(tilt_deg), math.radians(band_deg), 0.01
    predicted = retract_time(
        LIMITS, theta0, s_contact + theta0 * lever, s_contact - FREE_MARGIN, 1.0 / lever, band
    )
    rollout = _rollout(lever, theta0, s_contact, band, math.inf)
    assert predicted == pytest.approx(rollout, abs=0.03)
    # Mid-retract, at speed: the prediction from there.
    s_mid = s_contact + (theta0 - math.radians(1.5)) * lever
    args = (LIMITS, theta0 - math.radians(1.5), s_mid, s_contact - FREE_MARGIN, 1.0 / lever)
    assert retract_time(*args, v_start=0.005) < retract_time(*args)


def test_the_slow_top_spends_the_budget_and_no_more():
    """Checked every period: with time to spare the widest slow top; with none, none; in
    between, slow until the rest of the retract just fits, which ends it at the deadline."""
    lever, theta, s_contact = 0.28, math.radians(6.3), 0.01
    s, g = s_contact + theta * lever, 1.0 / lever
    default = retract_time(LIMITS, theta, s, s_contact - FREE_MARGIN, g)
    widest = retract_time(LIMITS, theta, s, s_contact - FREE_MARGIN, g, LIMITS.top_band)
    assert _rollout(lever, theta, s_contact, LIMITS.top_band, math.inf) == pytest.approx(
        widest, abs=0.03
    )
    assert _rollout(lever, theta, s_contact, LIMITS.top_band, default - 0.05) == pytest.approx(
        default, abs=0.03
    )
    end = 0.5 * (default + widest)
    assert _rollout(lever, theta, s_contact, LIMITS.top_band, end) == pytest.approx(end, abs=0.03)
    # The deadline: cycle_budget of the constant speed's cycle after contact.
    budget = deadline(LIMITS, s, s_contact, 1.0, 0.005)
    assert budget == pytest.approx(1.0 + LIMITS.cycle_budget * constant_cycle(s, s_contact, 0.005))
    # Unusable inputs: no slow top, no exception.
    assert deadline(LIMITS, s, s_contact, math.nan, 0.005) == -math.inf
    assert not can_stay_slow(LIMITS, theta, s, s_contact, g, 0.0, math.nan, DT)


def test_the_trigger_starts_a_slow_top_then_the_retract_speeds_up():
    """Triggered early in a long push, the retract runs at v_cautious for top_band of tilt
    (decided on the low-passed tilt), then at the cap; the constant controller never does."""
    lever, theta0, s_contact = 0.28, math.radians(8.0), 0.01
    s0 = s_contact + theta0 * lever
    logic = PushLogic(PushConfig(limits=LIMITS), 1.0 / lever)
    st = PushState(phase=Phase.PUSH, s=s0, v=LIMITS.v_min, s_contact=s_contact, t_contact=0.0)
    st.theta_lp = theta0
    t, rows = 2.0, []
    while st.phase in (Phase.PUSH, Phase.RETRACT) and t < 30.0:
        theta = max(0.0, theta0 - (s0 - st.s) / lever)
        _step(logic, st, t, theta)
        rows.append((theta, st.v))
        t += DT
    assert st.top_tilt == pytest.approx(theta0 - LIMITS.top_band, abs=math.radians(0.15))
    assert math.isfinite(st.deadline)
    st_top = st.top_tilt
    theta, v = np.array(rows).T
    in_top = theta > st_top + math.radians(0.05)
    assert in_top.sum() > 10 and np.all(-v[in_top] <= LIMITS.v_cautious + 1e-9)
    middle = (theta < st_top - math.radians(1.0)) & (theta > LIMITS.settle_tilt)
    assert (-v[middle]).max() == pytest.approx(LIMITS.speed_cap(1.0 / lever))

    constant = PushLogic(PushConfig(controller="constant", limits=LIMITS), 1.0 / lever)
    st = PushState(phase=Phase.PUSH, s=s0, v=0.005, s_contact=s_contact, t_contact=0.0)
    _step(constant, st, 2.0, theta0)
    assert st.phase == Phase.RETRACT and st.deadline == -math.inf
