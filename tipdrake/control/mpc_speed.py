"""Receding-horizon push-speed scheduling: as fast as stays quasistatic and safe (pure).

The push ends when the measured force falls to F_safe; the finger only reverses `latency_s`
later (filtering, debounce, control and arm lag), and meanwhile the object keeps tipping at
the push speed. Pushing at a constant, slow speed makes that overshoot small but the cycle
long. This module plans the fingertip speeds v_0..v_{N-1} over a short horizon so the push
runs at the speed cap while the predicted force is high and brakes, within the acceleration
bound, so that it reaches F_safe crawling at v_min.

Model (the same quasistatic one the estimator fits; F is the push force finger -> object):

    F(theta) = (a cos(theta) - b sin(theta)) / lever       a = m g d, b = m g z_c
    theta_{k+1} = theta_k + dtheta_dx * v_k * dt           (contact kinematics, given)

The latency constraint: a retract triggered at any instant t of the plan takes effect at the
tilt theta(t) + dtheta_dx v(t) latency_s, where the force must not be below
F_safe - undershoot:

    F(theta(t) + dtheta_dx v(t) latency_s) >= F_safe - undershoot.

F is strictly decreasing on its tipping branch, so this is exactly (no linearisation error)
the tilt bound theta(t) + dtheta_dx v(t) latency_s <= theta_u with theta_u = F^-1(F_safe -
undershoot): linear in the speeds. Speeds are constant within a step, so the worst instant of
step k is its end: theta_{k+1} + dtheta_dx v_k latency_s <= theta_u. The constraint only
matters until the trigger fires (theta reaches theta_s = F^-1(F_safe)); in the step that
contains the crossing it reduces to v_k <= v_min. The undershoot is chosen as the smallest
that keeps v_min feasible at the crossing: theta_u = theta_s + dtheta_dx v_min latency_s,
i.e. undershoot = F_safe - F(theta_u) (about |F'| dtheta_dx v_min latency_s, a few mN).

Which plan step contains the crossing depends on the speeds (a non-convex choice), so it is
fixed before each QP: steps before it carry the coupled tilt rows, steps from it on are
capped at v_min. Any choice is safe and only trades speed. It starts at the crossing of the
fastest reachable plan (no plan crosses earlier), or one step after the previous call's
when that is later, and moves to the solution's own crossing while that comes later (at
most `_MAX_PASSES` QPs per call). When the current speed is too high to brake in time (a
sudden model change), the caps relax to the hardest-braking profile, so the QP is always
feasible and the finger brakes as hard as allowed.

Whatever the model's error, the overshoot past the true trigger tilt stays below
omega_max (latency_s + v_max / (2 a_max)), 1.3 deg by default, since the speed never
exceeds the tipping-rate cap: the finger keeps its speed for latency_s, then stops at
a_max. A good model brings it down to dtheta_dx v_min (latency_s + v_min / (2 a_max)).
v_min is the paper's 5 mm/s: the push reaches the trigger as the constant-speed baseline
does, so it overshoots no further than the baseline and the fit sees the same tilt range
(a slower crawl-in cuts the range, and the slope's (z_c's) information grows with the
range squared).

The retract uses the same quasistatic limits without the F_safe constraint: the retract data
are fitted too (`retract_speed`). It ends as the push began, slowly: the ends of the tilt
range carry the information (the low end most of the mass's), so from `settle_tilt` down
to the estimator's fit cut (`fit_tilt`) it runs at most at v_cautious, the paper's speed.
Once the fingertip is behind the point where it first touched the face it is out of contact,
and returns at v_free (and a_free); below the fit cut it speeds up at a_exit. Those pay for
the slow end and the faster crawl-in. What is left of the cycle budget (`cycle_budget` of
the constant speed's cycle, predicted where the push reversed:
tipdrake.control.cycle_budget) buys a dwell there, at most `top_dwell_s`: the slope (z_c)
information lies at the top of the range as the mass's lies at its low end.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

# Decision variables are in mm/s and the tilt rows in mm of fingertip travel, so OSQP's
# absolute tolerances are meaningful for speeds of a few mm/s.
_MM = 1e3
_MAX_PASSES = 3
_W_TRACK = 1.0  # per (mm/s)^2 below the cap: minimises the cycle time
_W_SMOOTH = 0.05  # per (mm/s)^2 of step-to-step change: no chattering between the caps
_TRACK_TAU_S = 0.3  # tracking weight decays over the horizon: brake late, like a min-time plan


@dataclass(frozen=True)
class SpeedLimits:
    """Speed bounds of the push and retract (SI).

    omega_max is the quasistatic tipping-rate bound. Its default of 5 deg/s keeps the tilt
    sensor's sample-and-hold lag (half a 25 Hz tag period) at 0.1 deg, the low end of the
    tag's own noise SD, and it is what a 50 % shorter cycle than the paper's 5 mm/s needs on
    the short objects (5 mm/s at a 0.18 m lever already tips at 1.6 deg/s).
    """

    v_max: float = 0.02  # m/s, fingertip speed cap
    v_min: float = 0.005  # m/s, never stall while pushing; the speed the trigger is met at
    a_max: float = 0.05  # m/s^2, braking (what keeps the trigger safe) and the retract
    # m/s^2, speeding up in the push. Every change of speed in contact is a torque I theta''
    # (object and tool) that the fit models only through a smoothed theta''; at a_max the
    # MPC's speed-ups were 0.1 s pulses that left 2 mN m ripples in the torque residuals.
    a_speed_up: float = 0.02
    omega_max: float = math.radians(5.0)  # rad/s
    latency_s: float = 0.06  # s, F crossing F_safe -> finger reverses
    v_cautious: float = 0.005  # m/s, while no force model is usable (the paper's speed)
    # rad: the retract's slow end, from settle_tilt down to fit_tilt (the estimator's
    # EstimatorSettings.min_fit_tilt: below it nothing is fitted, so the speed cap returns).
    settle_tilt: float = math.radians(2.0)
    fit_tilt: float = math.radians(1.0)
    # m/s^2, the retract's speed-up below fit_tilt: nothing there is fitted, so the torque
    # ripple that bounds a_speed_up does not matter; gentle enough for the object to follow.
    a_exit: float = 0.2
    v_free: float = 0.1  # m/s, the return out of contact (behind the touch point)
    a_free: float = 1.0  # m/s^2, ditto
    # s, the retract's dwell at the top (tipdrake.control.cycle_budget): where the push
    # reversed, the finger holds still for at most this long, as long as the rest of the
    # retract still ends within cycle_budget of the constant speed's cycle, predicted from
    # that reversal point with the constant speed's own braking, reversal and stop.
    top_dwell_s: float = 2.0
    cycle_budget: float = 0.49

    def __post_init__(self) -> None:
        bad = [f"{k}={v}" for k, v in vars(self).items() if not (math.isfinite(v) and v > 0)]
        if bad:
            raise ValueError(f"SpeedLimits must be finite and positive: {', '.join(bad)}")
        if self.fit_tilt >= self.settle_tilt:
            raise ValueError("SpeedLimits needs fit_tilt < settle_tilt")

    def speed_cap(self, dtheta_dx: float) -> float:
        """Fastest allowed fingertip speed: v_max or the tipping-rate bound, if lower."""
        return min(self.v_max, self.omega_max / dtheta_dx)

    def speed_floor(self, dtheta_dx: float) -> float:
        """v_min, unless the tipping-rate bound is lower: quasistatic wins over no-stall."""
        return min(self.v_min, self.speed_cap(dtheta_dx))


@dataclass(frozen=True)
class ForceModel:
    """The online estimator's push-force model F(theta) = (a cos th - b sin th) / lever.

    Written as F = R cos(theta + phi) / lever (R = hypot(a, b), phi = atan2(b, a)), it
    falls strictly on theta + phi in [0, pi], the tipping branch, so it can be inverted.
    """

    a: float  # N m, m g d
    b: float  # N m, m g z_c
    lever: float  # m, push height above the pivot
    valid: bool

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> ForceModel:
        """From the estimator's `force_model` port [a, b, lever, valid]."""
        a, b, lever, valid = (float(x) for x in np.asarray(vector, dtype=float).reshape(4))
        return cls(a, b, lever, bool(valid > 0.5))

    @property
    def is_usable(self) -> bool:
        """Finite, positive lever and F(0) > 0; `valid` alone does not guard garbage."""
        return (
            math.isfinite(self.a)
            and math.isfinite(self.b)
            and math.isfinite(self.lever)
            and self.lever > 0.0
            and self.a > 0.0
        )

    def force(self, theta: np.ndarray) -> np.ndarray:
        """Predicted push force at tilt theta, N."""
        theta = np.asarray(theta, dtype=float)
        return (self.a * np.cos(theta) - self.b * np.sin(theta)) / self.lever

    def tilt_at_force(self, force: float) -> float:
        """Tilt where the falling branch reaches `force`; beyond F's range, its ends."""
        amplitude = math.hypot(self.a, self.b)
        phi = math.atan2(self.b, self.a)
        return math.acos(min(1.0, max(-1.0, force * self.lever / amplitude))) - phi


@dataclass(frozen=True)
class SpeedPlan:
    """One solve: the speed to command now and the plan behind it.

    theta_plan[k] and f_plan[k] are the predicted tilt and force at the END of step k.
    status: "ok" (QP solved), "no-model" (cautious default), "fallback" (QP failed or the
    inputs were not finite: closed-form safe speed).
    """

    v_next: float  # m/s
    v_plan: np.ndarray  # (N,) m/s
    theta_plan: np.ndarray  # (N,) rad
    f_plan: np.ndarray  # (N,) N
    status: str
    solve_ms: float
    f_floor: float  # N, F_safe - undershoot: the least force a retract may see (NaN if none)


class SpeedScheduler:
    """Plans the push speed with one small QP per control period (OSQP, warm-started).

    Call `solve` once per `dt` and command v_next until the next call (the plan holds
    speeds piecewise constant over steps of dt; pick dt = the controller's period). The
    program is built once; each call only updates its coefficients and bounds.
    """

    def __init__(self, limits: SpeedLimits | None = None, horizon: int = 10, dt: float = 0.1):
        if horizon < 2 or not dt > 0.0:
            raise ValueError("SpeedScheduler needs horizon >= 2 and dt > 0")
        self.limits = limits or SpeedLimits()
        self.horizon = horizon
        self.dt = dt
        N = horizon
        self.t_end = dt * np.arange(1, N + 1)
        self._travel = dt * np.tril(np.ones((N, N)))  # (T v)[k]: travel to the end of step k
        self._prog = MathematicalProgram()
        self._v = self._prog.NewContinuousVariables(N, "v_mm_s")
        self._box = self._prog.AddBoundingBoxConstraint(np.zeros(N), np.ones(N), self._v)
        diff = np.eye(N) - np.eye(N, k=-1)  # row k: v_k - v_{k-1}; v_{-1} goes in the bounds
        self._accel = self._prog.AddLinearConstraint(diff, -np.ones(N), np.ones(N), self._v)
        self._tilt = self._prog.AddLinearConstraint(
            np.eye(N), np.full(N, -np.inf), np.ones(N), self._v
        )
        self._w_track = _W_TRACK * np.exp(-self.t_end / _TRACK_TAU_S)
        w = np.diag(self._w_track)
        self._Q = 2.0 * (w + _W_SMOOTH * diff.T @ w @ diff)
        self._cost = self._prog.AddQuadraticCost(self._Q, np.zeros(N), self._v, is_convex=True)
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        self._options.SetOption(OsqpSolver.id(), "eps_abs", 1e-4)
        self._options.SetOption(OsqpSolver.id(), "eps_rel", 1e-4)
        # Polishing prints to stdout whenever it is not needed; the tolerances suffice.
        self._options.SetOption(OsqpSolver.id(), "polishing", 0)
        self._previous: np.ndarray | None = None  # last plan (mm/s): the warm start
        self._crossing: int | None = None  # last plan's crossing step: the next one's hint

    def solve(
        self, theta: float, v_prev: float, dtheta_dx: float, model: ForceModel, f_safe: float
    ) -> SpeedPlan:
        """Plan from the tilt (rad), the speed commanded so far (m/s), the contact
        kinematics dtheta/dx (rad/m), the force model and F_safe (N). Never raises."""
        start = time.perf_counter()
        try:
            plan = self._plan_push(theta, v_prev, dtheta_dx, model, f_safe)
        except Exception:  # the control loop must get a speed, whatever failed
            plan = self._fallback(theta, v_prev, dtheta_dx, model, f_safe)
        return replace(plan, solve_ms=(time.perf_counter() - start) * 1e3)

    def _plan_push(
        self, theta: float, v_prev: float, dtheta_dx: float, model: ForceModel, f_safe: float
    ) -> SpeedPlan:
        if not model.valid:
            return self._no_model(theta, v_prev, dtheta_dx, model)
        finite = all(math.isfinite(x) for x in (theta, v_prev, dtheta_dx, f_safe))
        if not (finite and dtheta_dx > 0.0 and f_safe > 0.0 and model.is_usable):
            return self._fallback(theta, v_prev, dtheta_dx, model, f_safe)
        lim, N = self.limits, self.horizon
        v_hi, v_lo = lim.speed_cap(dtheta_dx), lim.speed_floor(dtheta_dx)
        v0 = self._reachable_start(v_prev, v_lo, v_hi)
        theta_s = model.tilt_at_force(f_safe)
        theta_u = theta_s + dtheta_dx * v_lo * lim.latency_s
        travel_s = (theta_s - theta) / dtheta_dx  # m of fingertip travel to the trigger
        travel_u = (theta_u - theta) / dtheta_dx  # ... to where a retract must have acted
        # Hardest braking: feasible for every row choice below, so the QP always is.
        v_slow = np.clip(v0 - lim.a_max * self.t_end, v_lo, v_hi)
        slow_rows = self._travel @ v_slow + lim.latency_s * v_slow
        late = np.flatnonzero(slow_rows > travel_u)
        crossing_cap = int(late[0]) if late.size else N
        v_fast = np.clip(v0 + lim.a_speed_up * self.t_end, v_lo, v_hi)
        crossing = self._first_beyond(v_fast, travel_s)  # no plan crosses earlier
        if self._crossing is not None:
            crossing = max(crossing, self._crossing - 1)  # one step later than last time
        crossing = min(crossing, crossing_cap)

        self._box.evaluator().set_bounds(np.full(N, v_lo * _MM), np.full(N, v_hi * _MM))
        down = np.full(N, lim.a_max * self.dt * _MM)
        up = np.full(N, lim.a_speed_up * self.dt * _MM)
        offset = np.zeros(N)
        offset[0] = v0 * _MM
        self._accel.evaluator().set_bounds(offset - down, offset + up)
        b = -2.0 * self._w_track * v_hi * _MM
        b[0] -= 2.0 * _W_SMOOTH * self._w_track[0] * v0 * _MM
        self._cost.evaluator().UpdateCoefficients(self._Q, b, 0.0, True)

        # A too-early crossing step only costs speed; re-solve with the plan's own crossing
        # until they agree: the first agreement is the earliest crossing, the shortest push.
        for _ in range(_MAX_PASSES):
            self._set_tilt_rows(crossing, travel_u, v_slow, v_lo)
            result = self._solver.Solve(self._prog, self._warm_start(v0), self._options)
            if not result.is_success():
                return self._fallback(theta, v_prev, dtheta_dx, model, f_safe)
            v_mm = np.asarray(result.GetSolution(self._v), dtype=float)
            found = min(self._first_beyond(v_mm / _MM, travel_s), crossing_cap)
            if found <= crossing:
                break
            crossing = found
        self._previous, self._crossing = v_mm, crossing
        v_plan = np.clip(v_mm / _MM, v_lo, v_hi)  # strip OSQP's tolerance-level excursions
        return self._plan(v_plan, theta, dtheta_dx, model, "ok", float(model.force(theta_u)))

    def _first_beyond(self, v_plan: np.ndarray, travel: float) -> int:
        """First step whose end lies beyond `travel` (m) of fingertip travel; N if none."""
        beyond = np.flatnonzero(self._travel @ v_plan > travel)
        return int(beyond[0]) if beyond.size else self.horizon

    def _set_tilt_rows(
        self, crossing: int, travel_u: float, v_slow: np.ndarray, v_lo: float
    ) -> None:
        """Rows k < crossing: travel to the end of step k plus the latency travel stays
        within travel_u. Rows from the crossing on: v_k <= v_min, or the hardest braking
        where even that is too late."""
        N = self.horizon
        A = np.zeros((N, N))
        ub = np.empty(N)
        A[:crossing] = self._travel[:crossing]
        A[np.arange(crossing), np.arange(crossing)] += self.limits.latency_s
        ub[:crossing] = travel_u * _MM
        A[np.arange(crossing, N), np.arange(crossing, N)] = 1.0
        ub[crossing:] = np.maximum(v_lo, v_slow[crossing:]) * _MM
        self._tilt.evaluator().UpdateCoefficients(A, np.full(N, -np.inf), ub)

    def _warm_start(self, v0: float) -> np.ndarray:
        """Previous plan shifted by one step (receding horizon); the start speed if none."""
        if self._previous is None:
            return np.full(self.horizon, v0 * _MM)
        return np.append(self._previous[1:], self._previous[-1])

    def _reachable_start(self, v_prev: float, v_lo: float, v_hi: float) -> float:
        """v_prev clipped to where [v_lo, v_hi] is one acceleration step away (a push from
        rest, or a speed above a cap that just dropped), so the bounds stay consistent:
        a_speed_up below the band (a_speed_up dt may be under v_min), a_max above it."""
        lim = self.limits
        return float(np.clip(v_prev, v_lo - lim.a_speed_up * self.dt, v_hi + lim.a_max * self.dt))

    def _forget(self) -> None:
        """A plan not from the QP: nothing to warm-start from or to take a hint from."""
        self._previous = None
        self._crossing = None

    def _no_model(
        self, theta: float, v_prev: float, dtheta_dx: float, model: ForceModel
    ) -> SpeedPlan:
        """Early in the push: ramp towards the cautious speed within the limits."""
        self._forget()
        v_hi, v_lo = self._band(dtheta_dx)
        v_target = min(max(self.limits.v_cautious, v_lo), v_hi)
        v_start = self._reachable_start(v_prev if math.isfinite(v_prev) else v_lo, v_lo, v_hi)
        reach = self.limits.a_max * self.t_end
        v_plan = np.clip(np.clip(v_target, v_start - reach, v_start + reach), v_lo, v_hi)
        return self._plan(v_plan, theta, dtheta_dx, model, "no-model", math.nan)

    def _fallback(
        self, theta: float, v_prev: float, dtheta_dx: float, model: ForceModel, f_safe: float
    ) -> SpeedPlan:
        """Closed-form safe speed, a degraded mode that holds or lowers the speed: the
        lowest of v_prev, the first step's tilt row solved for v, and the braking curve
        (v^2 - v_min^2) / (2 a_max) + latency v = travel left; clipped to the speed band, so
        it may brake harder than a_max (safety first). v_min when an input is unusable."""
        self._forget()
        lim = self.limits
        v_hi, v_lo = self._band(dtheta_dx)
        usable = (
            all(math.isfinite(x) for x in (theta, dtheta_dx, f_safe))
            and dtheta_dx > 0.0
            and f_safe > 0.0
            and model.is_usable
        )
        if not usable:
            return self._plan(
                np.full(self.horizon, v_lo), theta, dtheta_dx, model, "fallback", math.nan
            )
        theta_u = model.tilt_at_force(f_safe) + dtheta_dx * v_lo * lim.latency_s
        travel_u = max(0.0, (theta_u - theta) / dtheta_dx)
        v_row = travel_u / (self.dt + lim.latency_s)
        aL = lim.a_max * lim.latency_s
        v_brake = math.sqrt(aL * aL + v_lo * v_lo + 2.0 * lim.a_max * travel_u) - aL
        v_next = min(v_row, v_brake, v_prev if math.isfinite(v_prev) else v_lo)
        v_next = float(np.clip(v_next, v_lo, v_hi))
        return self._plan(
            np.full(self.horizon, v_next),
            theta,
            dtheta_dx,
            model,
            "fallback",
            float(model.force(theta_u)),
        )

    def _band(self, dtheta_dx: float) -> tuple[float, float]:
        """(cap, floor) of the speed; (v_min, v_min) if the kinematics are unusable."""
        if math.isfinite(dtheta_dx) and dtheta_dx > 0.0:
            return self.limits.speed_cap(dtheta_dx), self.limits.speed_floor(dtheta_dx)
        return self.limits.v_min, self.limits.v_min

    def _plan(
        self,
        v_plan: np.ndarray,
        theta: float,
        dtheta_dx: float,
        model: ForceModel,
        status: str,
        f_floor: float,
    ) -> SpeedPlan:
        theta_plan = theta + dtheta_dx * (self._travel @ v_plan)
        f_plan = model.force(theta_plan) if model.is_usable else np.full(self.horizon, np.nan)
        return SpeedPlan(float(v_plan[0]), v_plan, theta_plan, f_plan, status, 0.0, f_floor)


def retract_speed(
    limits: SpeedLimits,
    v_prev: float,
    dtheta_dx: float,
    period: float,
    slow: bool = False,
    accel: float | None = None,
) -> float:
    """Signed fingertip speed along the push (negative: retracting) for the next period.

    The object settles back on the finger during the retract and those data are fitted
    too, so the same quasistatic cap applies; there is no F_safe constraint (the force
    grows back as theta falls). The speed ramps from v_prev at a_max: the reversal from
    the push is acceleration-bounded as well, and so is every change of speed after it.
    slow: in the retract's slow end (`settle_start_tilt` down to limits.fit_tilt), where
    the target is v_cautious. accel: the ramp rate instead of a_max (limits.a_exit below
    the fit cut).
    """
    g = dtheta_dx if math.isfinite(dtheta_dx) and dtheta_dx > 0.0 else math.inf
    v_cap = limits.speed_cap(g) if math.isfinite(g) else limits.v_min
    if slow:
        v_cap = min(v_cap, limits.v_cautious)
    v_start = v_prev if math.isfinite(v_prev) else 0.0
    step = (limits.a_max if accel is None else accel) * period
    return float(np.clip(-v_cap, v_start - step, v_start + step))


def settle_start_tilt(limits: SpeedLimits, v_prev: float, dtheta_dx: float) -> float:
    """Tilt (rad) where the retract must begin braking, at a_max from its speed v_prev, to be
    at v_cautious by limits.settle_tilt."""
    v = abs(v_prev) if math.isfinite(v_prev) else 0.0
    braking = max(0.0, v * v - limits.v_cautious**2) / (2.0 * limits.a_max)
    g = dtheta_dx if math.isfinite(dtheta_dx) and dtheta_dx > 0.0 else 0.0
    return limits.settle_tilt + g * braking
