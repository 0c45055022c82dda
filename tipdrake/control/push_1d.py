"""A 1-D quasistatic push to the trigger point, for checking speed schedules (pure numpy).

The object follows the finger without dynamics: the ball centre moves horizontally at a
fixed height above the pivot and the tilt is whatever keeps the face on it
(mechanics.tilt_from_contact); the push force is the restoring torque over that height. The
retract trigger fires when the force falls below F_safe and the finger keeps its commanded
speed for `latency_s` more before reversing, so the tilt it reaches then is the worst the
object sees. This isolates the scheduler from the Drake station: what it measures (time to
the trigger, overshoot past it) depends only on the schedule, the model and the latency.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tipdrake.control.mpc_speed import ForceModel, SpeedScheduler
from tipdrake.mechanics import STANDARD_GRAVITY, restoring_torque, tilt_from_contact


@dataclass(frozen=True)
class QuasistaticTipper:
    """An object tipping about its pivot under a horizontal push at height `push_height`."""

    mass: float  # kg
    z_c: float  # m, CoM height above the pivot
    d: float  # m, pivot to CoM projection
    push_height: float  # m, ball centre above the pivot
    standoff: float  # m, pushed face (plus ball radius) behind the pivot at rest
    g: float = STANDARD_GRAVITY

    def tilt(self, travel: float) -> float:
        """Tilt after `travel` m of fingertip motion from first contact."""
        return float(tilt_from_contact(travel - self.standoff, self.push_height, self.standoff))

    def dtheta_dx(self, travel: float, step: float = 1e-6) -> float:
        """Contact kinematics: tilt per metre of fingertip travel, here."""
        return (self.tilt(travel + step) - self.tilt(travel)) / step

    def force(self, theta: float) -> float:
        """Push force needed to hold tilt theta, N."""
        return float(restoring_torque(theta, self.mass, self.z_c, self.d, self.g)) / (
            self.push_height
        )

    def force_model(self, z_c_error: float = 0.0) -> ForceModel:
        """The estimator's model of this object; z_c_error biases its CoM height (fraction)."""
        weight = self.mass * self.g
        return ForceModel(
            weight * self.d, weight * self.z_c * (1.0 + z_c_error), self.push_height, True
        )


@dataclass(frozen=True)
class PushOutcome:
    """Where the trigger fired and how far the object went before the finger reversed."""

    t_trigger: float  # s from the start of the push
    theta_trigger: float  # rad
    theta_max: float  # rad, at t_trigger + latency
    v_trigger: float  # m/s, commanded when the trigger fired
    t: np.ndarray  # (n,) s, one sample per control period
    v: np.ndarray  # (n,) m/s, commanded
    theta: np.ndarray  # (n,) rad
    force: np.ndarray  # (n,) N
    status: list[str]  # (n,) scheduler status per period ("constant" for a fixed speed)
    solve_ms: np.ndarray  # (n,) ms, scheduler solve times (0 for a fixed speed)

    @property
    def overshoot(self) -> float:
        """Tilt past the trigger point before the retract took effect, rad."""
        return self.theta_max - self.theta_trigger


def mpc_policy(
    scheduler: SpeedScheduler,
    tipper: QuasistaticTipper,
    f_safe: float,
    model: ForceModel,
    model_after: float = math.radians(1.0),
) -> Callable[[float, float, float], tuple[float, str, float]]:
    """Speed policy from the scheduler; the model counts as valid only past `model_after`
    (rad), as the online estimator needs some tilt before its fit is usable."""
    invalid = ForceModel(math.nan, math.nan, math.nan, False)

    def policy(travel: float, theta: float, v_prev: float) -> tuple[float, str, float]:
        current = model if theta >= model_after else invalid
        plan = scheduler.solve(theta, v_prev, tipper.dtheta_dx(travel), current, f_safe)
        return plan.v_next, plan.status, plan.solve_ms

    return policy


def constant_policy(speed: float) -> Callable[[float, float, float], tuple[float, str, float]]:
    """The paper's baseline: one speed throughout."""

    def policy(travel: float, theta: float, v_prev: float) -> tuple[float, str, float]:
        return speed, "constant", 0.0

    return policy


def simulate_push(
    tipper: QuasistaticTipper,
    f_safe: float,
    policy: Callable[[float, float, float], tuple[float, str, float]],
    period: float,
    latency_s: float,
    sim_dt: float = 1e-3,
    t_max: float = 120.0,
) -> PushOutcome:
    """Push from first contact (at rest) until the trigger fires plus the latency.

    The policy (travel, theta, v_prev) -> (speed, status, solve_ms) is asked once per
    `period` and its speed held in between, also during the latency (the controller does not
    know about the trigger yet). Raises RuntimeError if the trigger never fires by t_max.
    """
    steps_per_call = max(1, round(period / sim_dt))
    travel, v, t_trigger, theta_trigger, v_trigger = 0.0, 0.0, math.nan, math.nan, math.nan
    log_t, log_v, log_theta, log_f, log_status, log_ms = [], [], [], [], [], []
    for i in range(round(t_max / sim_dt)):
        t = i * sim_dt
        theta = tipper.tilt(travel)
        if math.isnan(t_trigger) and tipper.force(theta) < f_safe:
            t_trigger, theta_trigger, v_trigger = t, theta, v
        if not math.isnan(t_trigger) and t >= t_trigger + latency_s:
            return PushOutcome(
                t_trigger,
                theta_trigger,
                theta,
                v_trigger,
                np.array(log_t),
                np.array(log_v),
                np.array(log_theta),
                np.array(log_f),
                log_status,
                np.array(log_ms),
            )
        if i % steps_per_call == 0:
            v, status, solve_ms = policy(travel, theta, v)
            log_t.append(t)
            log_v.append(v)
            log_theta.append(theta)
            log_f.append(tipper.force(theta))
            log_status.append(status)
            log_ms.append(solve_ms)
        travel += v * sim_dt
    raise RuntimeError(f"the force never fell below F_safe = {f_safe:.3f} N in {t_max} s")
