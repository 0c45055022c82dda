"""The safety envelope of a push: how close to theta* it may end, and the smallest eta that
keeps it there (pure, no Drake).

Two things stand between a push and a topple, and both need room before theta*:

- the theta* watchdog (safety_rules, THETA_STAR_MARGIN) aborts at theta > theta*_pred - M,
  and the object keeps tipping while the abort takes effect. So M holds a base margin, the
  prediction's own uncertainty (prediction_sds SDs of a relative error theta_star_rel_sd:
  the online model is fitted on the push alone, where friction and lift-off bias it), and
  the tilt still gained after the call: the finger keeps its speed v for latency_s, then
  brakes at decel, which adds dtheta/dx (v latency_s + v^2 / (2 decel)); and the tilt's
  own age (camera latency and frame hold): the watchdog sees the object where it was.
- the retract trigger fires where the force falls to eta F_max. On the quasistatic branch
  F(theta) / F_max = sin(theta* - theta) / sin(theta*) (a pushed height that stays
  constant), so eta leaves a gap asin(eta sin(theta*)) before theta*. A trigger inside M
  would be overtaken by the watchdog, and one past it would topple the object, so the
  smallest eta that is safe is the one whose gap is M plus the trigger's own lag
  (trigger_lag_s at the current tipping rate) and a few SDs of a tag frame's noise, which
  the watchdog's median of three frames damps but does not remove:
  eta_min = sin(M + lag + noise) / sin(theta*). It must also stay above the force noise:
  eta F_max at least force_sds SDs of the trigger's filtered force, or the noise, not the
  object, decides when the trigger fires.

Every margin is in the tilt the tilt source measures: theta* is predicted in it too, so a
tag zero offset cancels.

No `from __future__ import annotations` here: pydrake's yaml_load_typed reads
EnvelopeConfig's annotations as real types (it is part of SafetyConfig).
"""

import math
from dataclasses import dataclass

# No eta above this is offered as a floor: a push stopped at 90 % of its peak force barely
# leaves lift-off, and the fit has nothing to work with; such a trial is refused instead.
MAX_ETA_FLOOR = 0.9


@dataclass
class EnvelopeConfig:
    """The envelope's parameters, SI (angles in rad).

    latency_s and decel are the controller's: PushRetractController turns round within
    about latency_s of a call (force filter, debounce, command filters and arm lag) and
    brakes at SpeedLimits.a_max. AddExperimentSystems sets both from the trial's limits.
    """

    # rad, base margin below theta*_pred: the tag's noise (0.2 deg a frame) must not reach
    # the watchdog's threshold on a nominal trial at eta = 0.1.
    theta_margin: float = math.radians(0.3)
    theta_star_rel_sd: float = 0.01  # 1 SD of the online theta* prediction, relative
    prediction_sds: float = 2.0  # SDs of the prediction the margin covers
    latency_s: float = 0.1  # s, call -> the finger starts braking
    decel: float = 0.05  # m/s^2, braking
    trigger_lag_s: float = 0.05  # s, force filter plus debounce of the eta trigger
    force_sds: float = 5.0  # eta F_max above this many SDs of the trigger's force noise
    tilt_noise_sds: float = 2.0  # SDs of a tag frame's noise between trigger and watchdog

    def validate(self) -> None:
        for name in ("decel", "prediction_sds", "force_sds"):
            if not getattr(self, name) > 0:
                raise ValueError(f"EnvelopeConfig.{name} must be positive")
        names = (
            "theta_margin",
            "theta_star_rel_sd",
            "latency_s",
            "trigger_lag_s",
            "tilt_noise_sds",
        )
        for name in names:
            if not getattr(self, name) >= 0:
                raise ValueError(f"EnvelopeConfig.{name} must be non-negative")


def stopping_tilt(
    speed: float, dtheta_dx: float, config: EnvelopeConfig, tilt_age: float = 0.0
) -> float:
    """Tilt (rad) gained after a stop is called at `speed` (m/s towards the object) on a
    tilt `tilt_age` s old."""
    v = max(float(speed), 0.0)
    age = max(float(tilt_age), 0.0) if math.isfinite(tilt_age) else 0.0
    return dtheta_dx * (v * (config.latency_s + age) + v * v / (2.0 * config.decel))


def watchdog_margin(
    theta_star: float,
    speed: float,
    dtheta_dx: float,
    config: EnvelopeConfig,
    tilt_age: float = 0.0,
) -> float:
    """How far below the predicted theta* (rad) the watchdog must abort at this speed."""
    prediction = config.prediction_sds * config.theta_star_rel_sd * abs(theta_star)
    return config.theta_margin + prediction + stopping_tilt(speed, dtheta_dx, config, tilt_age)


def trigger_gap(theta_star: float, eta: float) -> float:
    """Tilt (rad) between the eta trigger and theta* on the quasistatic force curve."""
    return math.asin(min(1.0, max(0.0, eta) * math.sin(theta_star)))


def eta_floor(
    theta_star: float,
    speed: float,
    dtheta_dx: float,
    config: EnvelopeConfig,
    force_noise_ratio: float = 0.0,
    tilt_age: float = 0.0,
    tilt_sd: float = 0.0,
) -> float:
    """The smallest eta the watchdog can guarantee for this theta* and speed (see the module
    docstring). force_noise_ratio: the trigger's filtered force noise SD over F_max;
    tilt_sd: a tag frame's noise SD (rad). Returns a value above MAX_ETA_FLOOR (up to inf)
    when no eta leaves the room needed."""
    if not theta_star > 0:
        return math.inf
    lag = dtheta_dx * max(float(speed), 0.0) * config.trigger_lag_s
    noise = config.tilt_noise_sds * max(float(tilt_sd), 0.0)
    gap = watchdog_margin(theta_star, speed, dtheta_dx, config, tilt_age) + lag + noise
    if gap >= theta_star:
        return math.inf
    return max(math.sin(gap) / math.sin(theta_star), config.force_sds * force_noise_ratio)
