"""Safety rules of a tipping trial: when to abort the push at once (pure numpy, no Drake).

The push-retract experiment is only safe while its assumptions hold: the object tips about
its pivot edge without sliding, the force stays moderate, the tilt stays short of the
toppling angle, and the sensors are alive. Each rule below watches one of these and the
FIRST violation is latched with a one-line reason carrying the numbers, because a refused
trial must say what went wrong, and later faults are usually consequences of the first.

Rules are armed only while the finger can hurt the object: the push and retract phases
(phase 2 and 3 of the controller); the stale-tilt rule only while pushing (the retract is
safe blind: it moves away from the object).

- FORCE_CAP: |force| of the wrench above config.force_cap.
- THETA_LIMIT: |theta| above the absolute cap config.theta_limit.
- THETA_STAR_MARGIN: the median of the last three fresh tilt frames above the estimator's
  predicted toppling angle less the envelope's margin at the fingertip's current speed
  (safety_envelope.watchdog_margin: a base margin, the prediction's uncertainty and the
  tilt gained while stopping, from that frame's age), once a prediction exists (theta_star
  NaN means none yet). The median, because one noisy or flipped frame must not abort a
  good trial; its lag (about a frame) is in its age.
- SLIP: the fingertip advanced along the push further than the tilt explains. For a rigid
  face tipping about a fixed pivot, the ball centre at (x, z) in the pivot frame {O} keeps
  z sin(theta) - x cos(theta) constant (the face's distance from the pivot plus the ball
  radius). Its drop below the value at first contact (once the contact has lasted
  CONTACT_SETTLE_S) is how far the ball went into the face, i.e. how far the object slid
  away (or the contact moved) instead of tipping; it is converted to distance along the push.
  To first order this is advance - z delta_theta; the exact form also stays right at large
  tilt and when the finger's height changes. Tag noise
  (0.2-0.9 deg per frame is 1-4 mm at a 0.28 m push height) is of the size of the limit, so
  the measure is low-pass filtered (config.slip_filter_s) and updated on fresh tilt samples
  only; the tilt at contact is the mean rest tilt before contact.
- WRENCH_STALE: the wrench bit-identical for longer than config.stale_wrench_s while in
  contact or pushing: a real, noisy sensor never repeats itself, a frozen stream does.
- TILT_STALE: tilt_age above config.stale_tilt_s while pushing.
- FEEDBACK_STALE: the fingertip position (forward kinematics of the measured joints)
  bit-identical for longer than config.stale_feedback_s while pushing: a pushing arm always
  moves, so no new joint feedback means the robot link is lost (the robot then holds its
  last command, so the limit costs no safety; on hardware the EGM session's own timeout,
  shorter, reports first).
- BAD_INPUT: a NaN/inf input while armed (theta_star NaN and tilt_age +inf are legitimate:
  no prediction yet, no tilt sample yet). A non-finite phase is a fault in any phase: it is
  what decides whether the rules are armed.

The rules' memory is an immutable SafetyState, advanced by SafetyRules.step, so a Drake
system can keep it in its Context (cloning and resetting contexts then just work);
SafetyRules.update is the stateful convenience for offline use.

No `from __future__ import annotations` here: pydrake's yaml_load_typed reads SafetyConfig's
annotations as real types.
"""

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np

from tipdrake.control.safety_envelope import EnvelopeConfig, watchdog_margin
from tipdrake.mechanics import PivotGeometry

PUSH_PHASE = 2  # PushRetractController's `phase` output while pushing
RETRACT_PHASE = 3  # ... while retracting on the estimator's trigger
# A contact counts for the slip rule once it has lasted this long: the arm's start-up jerk
# shows in the tared wrench as a spike (4.9 N for ~6 ms in a scripted station push) that a
# force-threshold contact flag may take for a touch while the finger is still 10 mm away.
CONTACT_SETTLE_S = 0.05
SPEED_FILTER_S = 0.02  # s, low-pass of the fingertip's differenced speed along the push


@dataclass
class SafetyConfig:
    """Limits of the safety rules, SI units (angles in rad).

    The theta* watchdog's margin is the envelope's (safety_envelope.watchdog_margin). A
    nominal trial's trigger must come before it, or the watchdog refuses good trials: the
    eta floor (safety_envelope.eta_floor) raises any eta whose trigger would come later.
    """

    force_cap: float = 30.0  # N, |force| of the wrench
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)
    theta_limit: float = math.radians(35.0)  # rad, absolute cap on |theta|
    slip_distance: float = 0.004  # m, advance along the push beyond what the tilt explains
    slip_filter_s: float = 0.3  # s, time constant of the low-pass on the slip measure
    stale_wrench_s: float = 0.05  # s, bit-identical wrench while in contact or pushing
    stale_tilt_s: float = 0.25  # s, tilt_age limit while pushing
    stale_feedback_s: float = 0.5  # s, bit-identical fingertip position while pushing


class FaultCode(enum.IntEnum):
    """What stopped the trial (the SafetyMonitor's `fault_code` output)."""

    NONE = 0
    FORCE_CAP = 1
    THETA_LIMIT = 2
    THETA_STAR_MARGIN = 3
    SLIP = 4
    WRENCH_STALE = 5
    TILT_STALE = 6
    BAD_INPUT = 7
    FEEDBACK_STALE = 8


@dataclass(frozen=True)
class SafetyState:
    """Everything the rules remember between samples (immutable; NaN = not yet known)."""

    fault: FaultCode = FaultCode.NONE
    reason: str = ""
    t_fault: float = math.nan
    wrench: tuple = ()  # the last wrench seen, to detect a frozen stream
    t_wrench_changed: float = math.nan
    p: tuple = ()  # the last fingertip position seen, to detect lost joint feedback
    t_p_changed: float = math.nan
    tilt_age: float = math.inf  # previous tilt_age: a drop marks a fresh tilt sample
    t_contact: float = math.nan  # start of the current contact
    theta_rest: float = math.nan  # mean of the fresh tilt samples before the anchor
    rest_samples: int = 0
    anchor: float = math.nan  # z sin(theta) - x cos(theta) of the ball centre at contact
    slip: float = math.nan  # m, filtered slip measure along the push
    t_slip: float = math.nan
    x_prev: float = math.nan  # fingertip along the push at the previous sample, m
    t_prev: float = math.nan
    speed: float = 0.0  # m/s, the fingertip's filtered speed along the push
    frames: tuple = ()  # up to the last three fresh tilt frames: (capture time, theta)

    def __deepcopy__(self, memo) -> "SafetyState":
        # Immutable, so the copy Drake makes of abstract state on every update can be the
        # object itself (a field-by-field deep copy was 5 % of a closed-loop trial).
        return self


class SafetyRules:
    """The rules for one trial's geometry: push_direction (unit 3-vector in W, horizontal)
    and the pivot geometry, whose frame {O} the slip rule works in."""

    def __init__(self, config: SafetyConfig, geometry: PivotGeometry, push_direction):
        positive = (
            "force_cap",
            "theta_limit",
            "slip_distance",
            "stale_wrench_s",
            "stale_feedback_s",
        )
        for name in positive:
            if not getattr(config, name) > 0:
                raise ValueError(f"SafetyConfig.{name} must be positive")
        for name in ("slip_filter_s", "stale_tilt_s"):
            if not getattr(config, name) >= 0:
                raise ValueError(f"SafetyConfig.{name} must be non-negative")
        config.envelope.validate()
        u = np.asarray(push_direction, dtype=float).reshape(3)
        norm = float(np.linalg.norm(u))
        if not math.isfinite(norm) or norm < 1e-9:
            raise ValueError("push direction has zero length")
        u = u / norm
        along = float(u @ geometry.push_direction)
        if along < 0.5:
            raise ValueError(
                f"push direction {np.round(u, 3).tolist()} is more than 60 deg off the "
                f"pivot frame's push axis {np.round(geometry.push_direction, 3).tolist()}"
            )
        self.config = config
        self.geometry = geometry
        self.push_direction = u
        self._along = along
        self.state = SafetyState()

    @property
    def fault(self) -> FaultCode:
        return self.state.fault

    @property
    def reason(self) -> str:
        return self.state.reason

    def update(
        self, t, wrench, theta, tilt_age, p_fingertip, theta_star, phase, contact
    ) -> tuple[FaultCode, str]:
        """Advance by one sample; returns the latched (fault, reason), NONE and "" if none."""
        self.state = self.step(
            self.state, t, wrench, theta, tilt_age, p_fingertip, theta_star, phase, contact
        )
        return self.state.fault, self.state.reason

    def step(
        self,
        state: SafetyState,
        t: float,
        wrench,
        theta: float,
        tilt_age: float,
        p_fingertip,
        theta_star: float,
        phase: float,
        contact: float,
    ) -> SafetyState:
        """The state after one sample (pure). Once a fault is latched nothing changes.

        wrench: (6,) torque then force (sensor frame; only |force| and bit-identity are
        used); theta: raw tilt (rad); tilt_age: s since the last fresh tilt sample;
        p_fingertip: (3,) ball centre in W; theta_star: predicted toppling angle or NaN;
        phase: the controller's phase; contact: 0/1.
        """
        if state.fault != FaultCode.NONE:
            return state
        t = float(t)
        wrench = tuple(float(w) for w in np.asarray(wrench).reshape(6))
        p = np.asarray(p_fingertip, dtype=float).reshape(3)
        theta, tilt_age, theta_star = float(theta), float(tilt_age), float(theta_star)
        phase, contact = float(phase), float(contact)

        bad = _bad_inputs(wrench, theta, tilt_age, p, theta_star, phase, contact)
        phase_i = round(phase) if math.isfinite(phase) else -1
        armed = phase_i in (PUSH_PHASE, RETRACT_PHASE)
        pushing = phase_i == PUSH_PHASE
        in_contact = contact > 0.5
        if bad and (armed or not math.isfinite(phase)):
            return self._latch(state, t, FaultCode.BAD_INPUT, "non-finite input: " + ", ".join(bad))

        state = self._track(state, t, wrench, theta, tilt_age, p, pushing, armed, in_contact)
        if not armed or bad:
            return state
        cfg = self.config
        frozen_for = t - state.t_wrench_changed
        if (pushing or in_contact) and frozen_for > cfg.stale_wrench_s:
            return self._latch(
                state,
                t,
                FaultCode.WRENCH_STALE,
                f"F/T wrench bit-identical for {frozen_for:.3f} s while "
                f"{'pushing' if pushing else 'in contact'} (limit {cfg.stale_wrench_s:.3f} s): "
                "the sensor stream is frozen",
            )
        if pushing and tilt_age > cfg.stale_tilt_s:
            return self._latch(
                state,
                t,
                FaultCode.TILT_STALE,
                f"no fresh tilt sample for {tilt_age:.3f} s while pushing "
                f"(limit {cfg.stale_tilt_s:.3f} s): tag lost or camera stalled",
            )
        still_for = t - state.t_p_changed
        if pushing and still_for > cfg.stale_feedback_s:
            return self._latch(
                state,
                t,
                FaultCode.FEEDBACK_STALE,
                f"fingertip position unchanged for {still_for:.3f} s while pushing (limit "
                f"{cfg.stale_feedback_s:.3f} s): no new joint feedback, the robot link is lost",
            )
        force = math.sqrt(wrench[3] ** 2 + wrench[4] ** 2 + wrench[5] ** 2)
        if force > cfg.force_cap:
            return self._latch(
                state,
                t,
                FaultCode.FORCE_CAP,
                f"force {force:.1f} N above the cap {cfg.force_cap:.1f} N",
            )
        if abs(theta) > cfg.theta_limit:
            return self._latch(
                state,
                t,
                FaultCode.THETA_LIMIT,
                f"tilt {math.degrees(theta):.1f} deg beyond the absolute limit "
                f"{math.degrees(cfg.theta_limit):.1f} deg",
            )
        if math.isfinite(theta_star):
            _, z = _xz(self.geometry, p)
            dtheta_dx = 1.0 / max(z, 1e-3)
            tilt, age = _median_frame(state.frames, t, theta, tilt_age)
            margin = watchdog_margin(theta_star, state.speed, dtheta_dx, cfg.envelope, age)
            if tilt > theta_star - margin:
                return self._latch(
                    state,
                    t,
                    FaultCode.THETA_STAR_MARGIN,
                    f"tilt {math.degrees(tilt):.1f} deg within {math.degrees(margin):.1f} deg "
                    f"of the predicted toppling angle {math.degrees(theta_star):.1f} deg "
                    f"(margin at {1e3 * state.speed:.1f} mm/s)",
                )
        if state.slip > cfg.slip_distance:
            return self._latch(
                state,
                t,
                FaultCode.SLIP,
                f"fingertip advanced {1e3 * state.slip:.1f} mm along the push beyond what the "
                f"tilt explains (limit {1e3 * cfg.slip_distance:.1f} mm): the object slides "
                "or the contact slipped",
            )
        return state

    def _track(self, state, t, wrench, theta, tilt_age, p, pushing, armed, in_contact):
        """Bookkeeping done in every phase: wrench changes, rest tilt, contact anchor, slip."""
        changes = {"tilt_age": tilt_age}
        if wrench != state.wrench:
            changes.update(wrench=wrench, t_wrench_changed=t)
        position = tuple(p.tolist())
        if position != state.p:
            changes.update(p=position, t_p_changed=t)
        if not in_contact:
            changes["t_contact"] = math.nan
        elif not math.isfinite(state.t_contact):
            changes["t_contact"] = t
        settled = in_contact and t - changes.get("t_contact", state.t_contact) >= CONTACT_SETTLE_S
        fresh = math.isfinite(theta) and (tilt_age == 0.0 or tilt_age < state.tilt_age)
        if fresh:
            changes["frames"] = (*state.frames[-2:], (t - tilt_age, theta))
        anchored = math.isfinite(state.anchor)
        tau = self.config.slip_filter_s
        x, z = _xz(self.geometry, p)
        if math.isfinite(x):
            dt = t - state.t_prev
            if dt > 0.0:
                speed = _low_pass(state.speed, (x - state.x_prev) / dt, dt, SPEED_FILTER_S)
                changes["speed"] = speed
            changes.update(x_prev=x, t_prev=t)
        if not anchored and fresh:
            n = state.rest_samples + 1
            mean = theta if n == 1 else state.theta_rest + (theta - state.theta_rest) / n
            changes.update(theta_rest=mean, rest_samples=n)
        if not anchored and pushing and settled:
            theta0 = state.theta_rest if math.isfinite(state.theta_rest) else theta
            changes.update(anchor=z * math.sin(theta0) - x * math.cos(theta0), slip=0.0, t_slip=t)
        if anchored and armed and settled and fresh:
            depth = state.anchor - (z * math.sin(theta) - x * math.cos(theta))
            slip = depth / (math.cos(theta) * self._along)
            changes.update(slip=_low_pass(state.slip, slip, t - state.t_slip, tau), t_slip=t)
        return replace(state, **changes)

    @staticmethod
    def _latch(state: SafetyState, t: float, code: FaultCode, reason: str) -> SafetyState:
        return replace(state, fault=code, reason=reason, t_fault=t)


def _median_frame(frames: tuple, t: float, theta: float, tilt_age: float) -> tuple[float, float]:
    """(tilt, age) of the median of the last three fresh frames; the raw sample until there
    are three."""
    if len(frames) < 3:
        return theta, tilt_age
    t_capture, tilt = sorted(frames, key=lambda frame: frame[1])[1]
    return tilt, t - t_capture


def _xz(geometry: PivotGeometry, p_W: np.ndarray) -> tuple[float, float]:
    """The ball centre's coordinates along the push and up, in the pivot frame {O}."""
    r = p_W - geometry.pivot_point
    return float(r @ geometry.push_direction), float(r[2])


def _low_pass(previous: float, value: float, dt: float, tau: float) -> float:
    """First-order low-pass over an irregular step dt; starts at the first value."""
    if not math.isfinite(previous) or tau <= 0.0:
        return value
    alpha = 1.0 - math.exp(-dt / tau)
    return previous + alpha * (value - previous)


def _bad_inputs(wrench, theta, tilt_age, p, theta_star, phase, contact) -> list[str]:
    """Names (and values) of the inputs that cannot be trusted."""
    bad = []
    if not all(math.isfinite(w) for w in wrench):
        bad.append(f"ft_sensor.wrench={list(wrench)}")
    if not math.isfinite(theta):
        bad.append(f"theta={theta}")
    if math.isnan(tilt_age) or tilt_age < 0:
        bad.append(f"tilt_age={tilt_age}")
    if not np.all(np.isfinite(p)):
        bad.append(f"fingertip.position={p.tolist()}")
    if math.isinf(theta_star):
        bad.append(f"theta_star={theta_star}")
    if not math.isfinite(phase):
        bad.append(f"phase={phase}")
    if not math.isfinite(contact):
        bad.append(f"contact={contact}")
    return bad
