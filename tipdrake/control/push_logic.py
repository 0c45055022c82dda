"""The push-retract state machine (pure): where the fingertip should be along the push line.

tare (at rest, out of contact) -> approach (slowly, until contact) -> push (constant height,
orientation locked; speed from the MPC or constant) -> retract (on the estimator's trigger
or the safety monitor's abort, back to the start; with the MPC, after a dwell where the
push reversed as long as the cycle budget affords, slowly over the last degree the fit
uses, then faster below it and fast once out of contact; an abort never dwells) -> hold
(the object rests; the log gets its after-contact samples). The output is s, the
fingertip's travel along the push direction from the start point; the LeafSystem turns it
into a pose for differential IK.
"""

from __future__ import annotations

import copy
import enum
import math
from dataclasses import dataclass

from tipdrake.control.cycle_budget import deadline, top_dwell
from tipdrake.control.mpc_speed import (
    ForceModel,
    SpeedLimits,
    SpeedScheduler,
    retract_speed,
    settle_start_tilt,
)

FREE_MARGIN = 0.001  # m behind the touch point before the retract counts as free space
TILT_LP_S = 0.1  # s, time constant of the tilt that places the retract's slow end


class Phase(enum.IntEnum):
    APPROACH = 0
    TARE = 1
    PUSH = 2
    RETRACT = 3
    HOLD = 4
    ABORT_RETRACT = 5


@dataclass
class PushConfig:
    controller: str = "mpc"  # "mpc" or "constant"
    speed: float = 0.005  # m/s, the paper's constant speed (approach, and "constant" mode)
    tare_s: float = 0.4
    settle_s: float = 0.3  # still, before the tare starts
    hold_s: float = 1.0
    max_approach: float = 0.03  # m of travel without contact: abort
    max_push: float = 0.15  # m of travel after contact: abort (nothing tips that far)
    mpc_period_s: float = 0.05
    limits: SpeedLimits | None = None


@dataclass
class PushState:
    phase: Phase = Phase.TARE
    phase_start: float = 0.0
    s: float = 0.0  # m along the push from the start point
    v: float = 0.0  # m/s
    s_contact: float = math.nan
    t_contact: float = math.nan
    t_home: float = math.nan  # back at the start after the retract
    next_mpc: float = 0.0
    v_target: float = 0.0
    a_cmd: float = 0.0  # m/s^2, the push's ramp rate towards v_target
    # The retract's slow end (mpc_speed.settle_start_tilt down to limits.fit_tilt): 0 before
    # it, 1 in it, 2 past it. Latched, and decided on a low-passed tilt (theta_lp), so the
    # tag's noise (0.2 deg a frame) neither toggles the speed nor ends the slow part early.
    settle: int = 0
    theta_lp: float = math.nan
    # The retract's dwell at the top (tipdrake.control.cycle_budget): the trigger makes
    # `deadline` NaN (to be decided); where the push has reversed, it is set from the
    # reversal point, and the finger holds still until `dwell_end` (NaN until then), so
    # that the rest of the retract still ends by the deadline. -inf: no dwell.
    deadline: float = -math.inf
    dwell_end: float = math.nan
    reason: str = ""

    def __deepcopy__(self, memo) -> PushState:
        # Only immutable fields: a shallow copy is a deep one (and far cheaper; Drake copies
        # abstract state on every update).
        return copy.copy(self)


class PushLogic:
    """One control period at a time: `step(...)` advances s and returns the phase."""

    def __init__(self, config: PushConfig, dtheta_dx: float):
        self.config = config
        self.limits = config.limits or SpeedLimits()
        self.dtheta_dx = dtheta_dx  # rad per m of fingertip travel (~1 / push height)
        self.scheduler = SpeedScheduler(self.limits) if config.controller == "mpc" else None

    def _enter(self, st: PushState, phase: Phase, t: float, reason: str = "") -> None:
        st.phase, st.phase_start = phase, t
        if reason:
            st.reason = reason

    def tare_active(self, st: PushState, t: float) -> bool:
        c = self.config
        return st.phase == Phase.TARE and t - st.phase_start >= c.settle_s

    def step(
        self,
        st: PushState,
        t: float,
        dt: float,
        *,
        contact: bool,
        retract: bool,
        abort: bool,
        theta: float,
        model: ForceModel,
        f_safe: float,
    ) -> PushState:
        c = self.config
        if math.isfinite(theta):
            if math.isfinite(st.theta_lp):
                st.theta_lp += (1.0 - math.exp(-dt / TILT_LP_S)) * (theta - st.theta_lp)
            else:
                st.theta_lp = theta
        if st.phase == Phase.TARE:
            if t - st.phase_start >= c.settle_s + c.tare_s:
                self._enter(st, Phase.APPROACH, t)
        elif st.phase == Phase.APPROACH:
            if abort:
                self._enter(st, Phase.ABORT_RETRACT, t, "safety abort before contact")
            elif contact:
                st.s_contact, st.t_contact = st.s, t
                st.next_mpc = t
                self._enter(st, Phase.PUSH, t)
            elif st.s > c.max_approach:
                self._enter(st, Phase.ABORT_RETRACT, t, "no contact within the approach")
            else:
                st.v = self._ramp(st.v, c.speed, dt)
        if st.phase == Phase.PUSH:
            if abort:
                self._enter(st, Phase.ABORT_RETRACT, t, "safety abort")
            elif retract:
                self._enter(st, Phase.RETRACT, t)
                if self.scheduler is not None:
                    st.deadline = math.nan  # decided where the push reverses
            elif st.s - st.s_contact > c.max_push:
                self._enter(st, Phase.ABORT_RETRACT, t, "pushed the travel limit without trigger")
            else:
                st.v = self._push_speed(st, t, dt, theta, model, f_safe)
        if st.phase in (Phase.RETRACT, Phase.ABORT_RETRACT):
            if abort:  # a fault during the retract ends (or forbids) the dwell at once
                st.dwell_end = t if math.isnan(st.dwell_end) else min(st.dwell_end, t)
            if st.s <= 0.0 and st.v <= 0.0:
                st.s, st.v, st.t_home = 0.0, 0.0, t
                self._enter(st, Phase.HOLD, t)
            else:
                st.v = self._retract_speed(st, t, dt)
        if st.phase == Phase.HOLD:
            st.v = 0.0
        st.s = st.s + st.v * dt
        if st.phase in (Phase.RETRACT, Phase.ABORT_RETRACT, Phase.HOLD):
            st.s = max(st.s, 0.0)
        return st

    def done(self, st: PushState, t: float) -> bool:
        return st.phase == Phase.HOLD and t - st.phase_start >= self.config.hold_s

    def _ramp(self, v: float, target: float, dt: float, rate: float | None = None) -> float:
        """v moved towards target by at most rate * dt (rate: a_max if not given)."""
        step = (self.limits.a_max if rate is None else rate) * dt
        return min(target, v + step) if target >= v else max(target, v - step)

    def _push_speed(self, st, t, dt, theta, model: ForceModel, f_safe: float) -> float:
        c = self.config
        if self.scheduler is None:
            return self._ramp(st.v, c.speed, dt)
        if t >= st.next_mpc:
            plan = self.scheduler.solve(theta, st.v, self.dtheta_dx, model, f_safe)
            st.v_target = plan.v_next
            st.next_mpc = t + c.mpc_period_s
            # Spread the change over the period: a piecewise-linear speed, where ramping
            # at the bound and holding would make every re-plan an acceleration pulse.
            bound = self.limits.a_speed_up if st.v_target > st.v else self.limits.a_max
            st.a_cmd = min(bound, abs(st.v_target - st.v) / c.mpc_period_s)
        return self._ramp(st.v, st.v_target, dt, st.a_cmd)

    def _tilt_now(self, st: PushState) -> float:
        """The low-passed tilt with its lag behind a ramp added back from the speed."""
        return st.theta_lp + TILT_LP_S * st.v * self.dtheta_dx

    def _retract_speed(self, st: PushState, t: float, dt: float) -> float:
        c = self.config
        lim = self.limits
        a_stop = lim.a_max
        if self.scheduler is None or st.phase == Phase.ABORT_RETRACT:
            target = -c.speed if self.scheduler is None else -lim.v_max
            v = self._ramp(st.v, target, dt)
        elif st.s < st.s_contact - FREE_MARGIN:
            # Behind where the ball first touched the upright face: nothing can be touched
            # (a tilted object only leans further away), so it is free space.
            v, a_stop = max(-lim.v_free, st.v - lim.a_free * dt), lim.a_free
        else:
            # The low-pass lags a ramp by its time constant: add it back from the speed.
            theta = self._tilt_now(st)
            if st.v <= 0.0 and math.isnan(st.dwell_end):  # the push has just reversed
                if math.isnan(st.deadline):
                    st.deadline = deadline(lim, st.s, st.s_contact, st.t_contact, c.speed)
                dwell = top_dwell(
                    lim, theta, st.s, st.s_contact - FREE_MARGIN, self.dtheta_dx, st.deadline - t
                )
                st.dwell_end = t + dwell
            if t < st.dwell_end:
                return 0.0
            if st.settle == 0 and theta < settle_start_tilt(lim, st.v, self.dtheta_dx):
                st.settle = 1
            if st.settle == 1 and theta < lim.fit_tilt:
                st.settle = 2
            v = retract_speed(
                lim,
                st.v,
                self.dtheta_dx,
                dt,
                slow=st.settle == 1,
                accel=lim.a_exit if st.settle == 2 else None,
            )
        # Brake so as to stop at the start point (s = 0) instead of passing it: the fastest
        # speed from which steps of dt, each a_stop dt slower, cover at most s (the
        # continuous sqrt(2 a s) brakes harder than a_stop over the last steps).
        if st.s <= 0 or dt <= 0:
            return 0.0
        step = a_stop * dt
        v_stop = -step * (math.sqrt(0.25 + 2.0 * st.s / (step * dt)) - 0.5)
        return max(v, v_stop)
