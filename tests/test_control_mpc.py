"""MPC push-speed scheduling: limits, the latency constraint, degraded modes, the 1-D push."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.solvers import OsqpSolver

from tipdrake.control.mpc_speed import (
    ForceModel,
    SpeedLimits,
    SpeedScheduler,
    retract_speed,
)
from tipdrake.control.push_1d import (
    QuasistaticTipper,
    constant_policy,
    mpc_policy,
    simulate_push,
)
from tipdrake.control.push_logic import Phase, PushConfig, PushLogic, PushState

LIMITS = SpeedLimits()
# The box of objects.md (truth), pushed 0.28 m above its pivot; 5 mm ball behind a face 2 d
# from the pivot (the CoM sits at the centroid of the square footprint).
BOX = QuasistaticTipper(mass=0.658, z_c=0.14624, d=0.0462, push_height=0.28, standoff=0.0974)
MODEL = BOX.force_model()
F_SAFE = 0.1 * BOX.force(0.0)
G = 1.0 / BOX.push_height  # dtheta/dx at rest
THETA_S = MODEL.tilt_at_force(F_SAFE)
TOL_V = 1e-5  # m/s: OSQP tolerance (1e-4 mm/s) with margin


@pytest.fixture(scope="module")
def pushes():
    """The box at eta 0.1: MPC and the paper's constant 5 mm/s, same latency."""
    scheduler = SpeedScheduler(LIMITS)
    mpc = simulate_push(
        BOX, F_SAFE, mpc_policy(scheduler, BOX, F_SAFE, MODEL), scheduler.dt, LIMITS.latency_s
    )
    constant = simulate_push(BOX, F_SAFE, constant_policy(0.005), scheduler.dt, LIMITS.latency_s)
    return mpc, constant


def test_force_model_inverts_on_the_tipping_branch():
    for force in (0.9, 0.5, 0.1, 0.01):
        theta = MODEL.tilt_at_force(force)
        assert 0.0 < theta < math.atan2(BOX.d, BOX.z_c)
        assert MODEL.force(theta) == pytest.approx(force, abs=1e-12)
    assert ForceModel.from_vector(np.array([MODEL.a, MODEL.b, MODEL.lever, 1.0])) == MODEL


def test_speed_reaches_the_cap_far_from_f_safe():
    scheduler = SpeedScheduler(LIMITS)
    plan = scheduler.solve(math.radians(2.0), LIMITS.v_max, G, MODEL, F_SAFE)
    assert plan.status == "ok"
    np.testing.assert_allclose(plan.v_plan, LIMITS.v_max, atol=TOL_V)
    # From the floor it speeds up at a_speed_up (gentler than the braking bound) up to the
    # cap (the smoothing rounds the corner).
    plan = SpeedScheduler(LIMITS).solve(math.radians(2.0), LIMITS.v_min, G, MODEL, F_SAFE)
    assert LIMITS.a_speed_up < LIMITS.a_max
    ramp = LIMITS.v_min + LIMITS.a_speed_up * scheduler.dt * np.arange(1, 11)
    corner = int(np.argmax(ramp >= LIMITS.v_max))
    np.testing.assert_allclose(plan.v_plan[:corner], ramp[:corner], atol=TOL_V)
    np.testing.assert_allclose(plan.v_plan[corner + 1 :], LIMITS.v_max, atol=2e-4)
    # From rest (below the floor) the first step is the floor, reached within a_speed_up.
    plan = SpeedScheduler(LIMITS).solve(math.radians(2.0), 0.0, G, MODEL, F_SAFE)
    assert plan.status == "ok"
    assert plan.v_plan[0] == pytest.approx(LIMITS.v_min, abs=TOL_V)


def test_tipping_rate_bound_caps_the_speed_on_a_short_lever():
    g = 1.0 / 0.1  # a 0.1 m lever: v_max would tip at 11 deg/s
    plan = SpeedScheduler(LIMITS).solve(0.0, LIMITS.v_max, g, MODEL, F_SAFE)
    assert plan.status == "ok"
    assert np.all(plan.v_plan * g <= LIMITS.omega_max + TOL_V * g)
    assert plan.v_plan[-1] == pytest.approx(LIMITS.omega_max / g, abs=TOL_V)


def test_speed_falls_monotonically_to_v_min_as_the_force_nears_f_safe(pushes):
    mpc, _ = pushes
    peak = int(np.argmax(mpc.v))
    assert mpc.v[peak] == pytest.approx(LIMITS.v_max, abs=TOL_V)
    braking = mpc.v[peak:]
    assert np.all(np.diff(braking) <= TOL_V)
    assert mpc.v_trigger == pytest.approx(LIMITS.v_min, abs=2e-4)
    # Braking is late: at the cap until the force is within ~20 % of F_max of F_safe.
    still_fast = mpc.v >= 0.9 * LIMITS.v_max
    assert mpc.force[still_fast].min() < F_SAFE + 0.25 * BOX.force(0.0)


def test_latency_constraint_holds_along_every_plan():
    rng = np.random.default_rng(7)
    scheduler = SpeedScheduler(LIMITS)
    for _ in range(60):
        theta = THETA_S - rng.uniform(0.0, math.radians(5.0))
        v_prev = rng.uniform(LIMITS.v_min, LIMITS.v_max)
        plan = scheduler.solve(theta, v_prev, G, MODEL, F_SAFE)
        assert plan.status == "ok"
        undershoot = F_SAFE - plan.f_floor
        assert 0.0 < undershoot < 0.01  # N: a few mN, what a v_min crossing undershoots
        braking_ok = v_prev - LIMITS.a_max * scheduler.t_end <= LIMITS.v_min
        starts = np.concatenate([[theta], plan.theta_plan[:-1]])
        for k in range(scheduler.horizon):
            if not braking_ok[k]:
                break  # too fast to have braked yet: covered by the hardest braking
            if plan.theta_plan[k] <= THETA_S:  # whole step before the trigger point
                f_retract = MODEL.force(plan.theta_plan[k] + G * plan.v_plan[k] * LIMITS.latency_s)
                assert f_retract >= plan.f_floor - 1e-4
            elif starts[k] <= THETA_S:  # the trigger fires inside this step
                assert plan.v_plan[k] <= LIMITS.v_min + TOL_V


def test_acceleration_bound_holds(pushes):
    mpc, _ = pushes
    step = LIMITS.a_max * 0.1
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], mpc.v]))) <= step + TOL_V)
    plan = SpeedScheduler(LIMITS).solve(THETA_S - 0.01, LIMITS.v_max, G, MODEL, F_SAFE)
    v = np.concatenate([[LIMITS.v_max], plan.v_plan])
    assert np.all(np.abs(np.diff(v)) <= step + TOL_V)


def test_invalid_model_gives_the_cautious_default():
    scheduler = SpeedScheduler(LIMITS)
    invalid = ForceModel(math.nan, math.nan, math.nan, False)
    plan = scheduler.solve(0.0, 0.0, G, invalid, math.nan)
    assert plan.status == "no-model"
    assert plan.v_next == pytest.approx(LIMITS.v_cautious)  # one a_max step from rest
    plan = scheduler.solve(0.0, LIMITS.v_max, G, invalid, F_SAFE)
    assert plan.status == "no-model"
    assert plan.v_next == pytest.approx(LIMITS.v_max - LIMITS.a_max * scheduler.dt)
    assert plan.v_plan[-1] == pytest.approx(LIMITS.v_cautious)


@pytest.mark.parametrize(
    "theta, v_prev, dtheta_dx, model, f_safe",
    [
        (math.nan, 0.01, G, MODEL, F_SAFE),
        (0.1, math.nan, G, MODEL, F_SAFE),
        (0.1, 0.01, math.nan, MODEL, F_SAFE),
        (0.1, 0.01, -G, MODEL, F_SAFE),
        (0.1, 0.01, G, MODEL, math.nan),
        (0.1, 0.01, G, ForceModel(math.nan, 1.0, 0.28, True), F_SAFE),
        (0.1, 0.01, G, ForceModel(-1.0, 1.0, 0.28, True), F_SAFE),
    ],
)
def test_garbage_input_falls_back_without_raising(theta, v_prev, dtheta_dx, model, f_safe):
    plan = SpeedScheduler(LIMITS).solve(theta, v_prev, dtheta_dx, model, f_safe)
    assert plan.status == "fallback"
    assert math.isfinite(plan.v_next)
    assert LIMITS.v_min - 1e-12 <= plan.v_next <= LIMITS.v_max + 1e-12


class _FailingSolver:
    def Solve(self, *args):
        raise RuntimeError("solver exploded")


def test_solver_failure_falls_back_to_the_closed_form_safe_speed():
    scheduler = SpeedScheduler(LIMITS)
    scheduler._solver = _FailingSolver()
    far = scheduler.solve(math.radians(2.0), 0.01, G, MODEL, F_SAFE)
    assert far.status == "fallback"
    assert far.v_next == pytest.approx(0.01)  # holds the speed, never speeds up
    theta = THETA_S - math.radians(0.2)
    near = scheduler.solve(theta, LIMITS.v_max, G, MODEL, F_SAFE)
    assert near.status == "fallback"
    assert LIMITS.v_min < near.v_next < 0.5 * LIMITS.v_max  # brakes hard, safety first
    # A retract triggered at the end of this step acts before the force passes the floor.
    f_retract = MODEL.force(theta + G * near.v_next * (scheduler.dt + LIMITS.latency_s))
    assert f_retract >= near.f_floor - 1e-9


def test_solver_not_converging_falls_back():
    scheduler = SpeedScheduler(LIMITS)
    scheduler._options.SetOption(OsqpSolver.id(), "max_iter", 1)
    plan = scheduler.solve(THETA_S - math.radians(1.0), 0.01, G, MODEL, F_SAFE)
    assert plan.status == "fallback"
    assert LIMITS.v_min <= plan.v_next <= 0.01


def test_retract_speed_is_quasistatic_and_acceleration_bounded():
    v = 0.002
    speeds = []
    for _ in range(20):
        v = retract_speed(LIMITS, v, G, 0.1)
        speeds.append(v)
    speeds = np.array(speeds)
    assert speeds[0] == pytest.approx(0.002 - 0.005)
    assert np.all(np.abs(np.diff(speeds)) <= LIMITS.a_max * 0.1 + 1e-12)
    assert speeds[-1] == pytest.approx(-LIMITS.speed_cap(G))
    assert retract_speed(LIMITS, -0.01, 1.0 / 0.1, 0.1) == pytest.approx(-LIMITS.omega_max * 0.1)


def _retract(st: PushState, tilt, until) -> tuple[PushState, np.ndarray]:
    """Step the MPC's PushLogic in its retract (4 ms periods) with the tilt tilt(s) until
    until(st); rows of (s, speed, acceleration)."""
    logic = PushLogic(PushConfig(limits=LIMITS), G)
    dt, t, rows = 0.004, 0.0, []
    while not until(st) and t < 30.0:
        v_before = st.v
        st = logic.step(
            st,
            t,
            dt,
            contact=True,
            retract=True,
            abort=False,
            theta=tilt(st.s),
            model=MODEL,
            f_safe=F_SAFE,
        )
        rows.append((st.s, st.v, (st.v - v_before) / dt))
        t += dt
    return st, np.array(rows)


def test_retract_ends_slowly_where_the_fit_ends():
    """From settle_tilt down to fit_tilt the retract runs at the paper's speed (the low end of
    the tilt carries the mass), braking at a_max to be there in time; below the fit cut the
    cap returns, reached at a_exit. Every change of speed above the cut stays within a_max,
    and a tilt that dithers across the band's edges does not make the speed dither."""
    rng = np.random.default_rng(0)
    _, rows = _retract(
        PushState(phase=Phase.RETRACT, s=0.03, s_contact=0.0, t_contact=0.0),
        tilt=lambda s: s * G + math.radians(0.2) * rng.standard_normal(),
        until=lambda st: st.s * G <= math.radians(0.2),
    )
    theta, speed, accel = rows[:, 0] * G, rows[:, 1], rows[:, 2]
    assert np.all(np.abs(accel) <= LIMITS.a_exit + 1e-9)
    assert np.all(np.abs(accel[theta > LIMITS.fit_tilt + math.radians(0.3)]) <= LIMITS.a_max + 1e-9)
    assert LIMITS.a_exit > LIMITS.a_max and np.abs(accel).max() > LIMITS.a_max
    band = (theta > LIMITS.fit_tilt + math.radians(0.6)) & (theta < LIMITS.settle_tilt - 1e-3)
    assert band.any() and np.all(-speed[band] <= LIMITS.v_cautious + 1e-9)
    assert (-speed[theta > math.radians(5.0)]).max() == pytest.approx(LIMITS.speed_cap(G))
    assert -speed[-1] > 1.5 * LIMITS.v_cautious  # speeding up again below the fit cut
    assert np.count_nonzero(np.diff(np.sign(accel[np.abs(accel) > 1e-9])) != 0) <= 3


def test_retract_returns_fast_once_out_of_contact_and_stops_at_the_start():
    """Behind the touch point the fingertip is in free space: v_free at a_free, then a stop
    at s = 0 without passing it. In front of it the quasistatic cap holds."""
    st, rows = _retract(
        PushState(phase=Phase.RETRACT, s=0.04, s_contact=0.032, t_contact=0.0),
        tilt=lambda s: 0.0,
        until=lambda st: st.phase != Phase.RETRACT,
    )
    assert st.phase == Phase.HOLD and st.s == 0.0
    s, v, a = rows.T
    assert np.all(s >= 0.0)
    in_contact = s > 0.032
    assert np.all(-v[in_contact] <= LIMITS.speed_cap(G) + 1e-9)
    assert -v.min() == pytest.approx(LIMITS.v_free)
    assert np.all(np.abs(a[:-1]) <= LIMITS.a_free + 1e-9)


def test_mpc_halves_the_time_to_f_safe_with_little_overshoot(pushes):
    mpc, constant = pushes
    assert mpc.t_trigger <= 0.5 * constant.t_trigger
    assert math.degrees(mpc.overshoot) < 0.5
    assert mpc.theta_max < math.atan2(BOX.d, BOX.z_c)
    assert mpc.status[0] == "no-model" and mpc.status[-1] == "ok"
    assert "fallback" not in mpc.status


def test_a_biased_model_still_stops_close_to_the_trigger():
    # z_c 3 % low: the model expects F_safe later than it comes (the unsafe side).
    scheduler = SpeedScheduler(LIMITS)
    policy = mpc_policy(scheduler, BOX, F_SAFE, BOX.force_model(z_c_error=-0.03))
    outcome = simulate_push(BOX, F_SAFE, policy, scheduler.dt, LIMITS.latency_s)
    assert math.degrees(outcome.overshoot) < 0.5


def test_push_speed_is_piecewise_linear_between_re_plans():
    """PushLogic spreads each re-plan's change of speed over the MPC period: constant
    acceleration within a period (no ramp-at-the-bound-then-hold pulses, which the inertia
    turns into torque ripple), speeding up at most at a_speed_up, braking at most at a_max."""
    config = PushConfig(limits=LIMITS)
    logic = PushLogic(config, G)
    st = PushState(phase=Phase.PUSH, v=config.speed, s_contact=0.0, t_contact=0.0)
    dt, t, samples = 0.004, 0.0, []
    while st.phase == Phase.PUSH and t < 30.0:
        theta = G * st.s
        v_before = st.v
        st = logic.step(
            st,
            t,
            dt,
            contact=True,
            retract=BOX.force(theta) <= F_SAFE,
            abort=False,
            theta=theta,
            model=MODEL,
            f_safe=F_SAFE,
        )
        samples.append((st.next_mpc, (st.v - v_before) / dt))  # the solve behind this step
        t += dt
    assert st.phase == Phase.RETRACT
    planned_by, a = (np.array(x) for x in zip(*samples[:-1], strict=True))
    assert a.max() <= LIMITS.a_speed_up + 1e-9 and a.min() >= -LIMITS.a_max - 1e-9
    assert a.max() > 0.5 * LIMITS.a_speed_up and a.min() < -0.5 * LIMITS.a_max  # it did both
    for solve in np.unique(planned_by):
        # Constant, but for the period's last step, which lands on the target.
        within = a[planned_by == solve][:-1]
        assert len(within) == 0 or np.ptp(within) < 1e-9, "the acceleration changes in a period"


@pytest.mark.parametrize("field", ["a_speed_up", "a_max", "v_min", "latency_s"])
def test_speed_limits_must_be_positive(field):
    with pytest.raises(ValueError, match=field):
        SpeedLimits(**{field: 0.0})
    with pytest.raises(ValueError, match=field):
        SpeedLimits(**{field: math.nan})
