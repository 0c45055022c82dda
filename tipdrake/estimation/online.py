"""The online side of the estimator: per-sample bookkeeping, the retract trigger, and a
recursive linear model of the torque, with the full fit delegated to the offline code.

Every sample (500 Hz) costs a few microseconds of scalar work: low-pass the push force,
track F_max after contact, debounce the eta * F_max trigger, and update the normal equations
of tau = a cos(theta) - b sin(theta) over the tipping samples (a 2x2 solve), which gives the
current force model for the MPC and the theta* prediction for the safety monitor. The
samples are kept in growing buffers so the full fit (`full_fit`) runs
tipdrake.estimation.estimate on exactly the log `tipdrake estimate` would read.
Pure Python + numpy: the Drake system is a thin wrapper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from tipdrake.control.safety_envelope import MAX_ETA_FLOOR, EnvelopeConfig, eta_floor
from tipdrake.estimation.estimate import LIFT_OFF_CLEAR, Estimate, EstimatorSettings, estimate
from tipdrake.eta import DEFAULT_ETA
from tipdrake.mechanics import PivotGeometry
from tipdrake.trial import Trial, TrialMeta


@dataclass
class OnlineConfig:
    eta: float = DEFAULT_ETA
    contact_force: float = 0.08  # N, filtered push force that means contact
    force_tau_s: float = 0.02  # low-pass time constant of the trigger's force
    min_contact_s: float = 0.5  # no trigger before this long in contact
    debounce_s: float = 0.03  # the force must stay below eta F_max this long
    # Tipping has begun (the object lifted off its far edge) once either of two signs shows.
    # The force: low-passed over tipping_tau_s, it fell below its peak by min_drop of it
    # or by drop_sds SDs of its noise (measured out of contact), whichever is more. The
    # force peaks where tipping starts (it rises while the contact loads), so this comes
    # after the peak; the noise floor matters on a soft contact, whose slow loading ramp
    # noise can dip below its running maximum. The tilt: low-passed over tipping_tau_s, it
    # rose above its mean at rest by tilt_sds SDs of its noise there (measured out of
    # contact, so the tag's residual zero offset and its noise on this rig set the bar) and
    # by at least min_tilt; on an object whose force falls slowly the tilt's sign comes
    # first. The force model is fitted only from the call (and min_model_tilt) on, and the
    # MPC pushes at the cautious speed until it is. F_max is tracked until the force's own
    # call, whichever sign came first.
    min_drop: float = 0.05
    drop_sds: float = 6.0
    tilt_sds: float = 6.0
    min_tilt: float = math.radians(0.25)
    tipping_tau_s: float = 0.1  # s; the call is not urgent, so filter more than the trigger
    model_min_samples: int = 50  # tipping samples before the force model is "valid"
    # rad: and the SD of their tilts. 50 samples are 0.1 s, two or three camera frames:
    # of nearly the same tilt, they made the 2x2 solve near-singular (b/a = 40 on a noisy
    # heart run at eta 0.65, a toppling angle of 1.4 deg at 1.3), and the watchdog refused
    # the trial. The SD is the normal equations' own: det / n^2 = var(theta) for small
    # tilt differences.
    model_min_tilt_sd: float = math.radians(0.1)
    # rad: the force model is fitted from tipping samples at or above this tilt only, the
    # offline fit's cut (EstimatorSettings.min_fit_tilt): below it the table still bears
    # inside the pivot edge, and on the heart the force still rises to 0.7 deg. Fitted from
    # the tilt's call (0.4-0.7 deg) on, 50 samples there predicted a toppling angle of 1.3
    # deg in 2 of 80 noisy heart runs at eta 0.65, and the watchdog refused them.
    min_model_tilt: float = EstimatorSettings().min_fit_tilt
    # rad: a second model is fitted from this tilt on, where a real base has lifted clear of
    # the table (estimate.LIFT_OFF_CLEAR), and takes over once it is valid itself: a base
    # still bearing inside its edge lowers the first model's lower samples and makes it
    # predict theta* long, which would leave the watchdog too late.
    clear_model_tilt: float = LIFT_OFF_CLEAR
    # rad: ... once its tilts spread this much (their SD): over a shorter spread the second
    # model's noise would cost more than the first's lift-off bias.
    clear_model_tilt_sd: float = math.radians(1.0)
    # s, the low-pass of each of the two differences that take the fingertip's acceleration
    # from its positions. With the log's tool_mass, the tool's inertial force m_tool a is
    # removed from what the trigger and the model see, as the offline fit removes it: the
    # F/T reads it too, and the MPC braking at 0.05 m/s^2 into the trigger with the 0.32 kg
    # tool lowered the reading by 16 mN. The noiseless heart's tilt range at eta 0.65 ended
    # at 9.63 deg without the correction and at 9.84 with it (the constant speed's: 9.83).
    accel_tau_s: float = 0.015
    # m, the known lever of finger friction about the logged point (a ball fingertip's
    # radius). The online model is fitted on the push alone, where friction cannot be told
    # apart from the weight (the offline joint fit can): without this correction theta* is
    # predicted short by friction -- by 3 deg on the heart -- and the watchdog would stop
    # good trials. 0 = unknown.
    friction_arm: float = 0.0
    # The safety envelope (tipdrake.control.safety_envelope): once the force model predicts
    # theta*, eta is raised to the smallest the theta* watchdog can guarantee at the current
    # speed, so a small eta ends in a retract, not in the watchdog's abort or a topple.
    # None: eta as given. AddExperimentSystems passes the safety monitor's own envelope.
    envelope: EnvelopeConfig | None = field(default_factory=EnvelopeConfig)


class _Buffer:
    """An append-only float array that doubles when full (amortised O(1) appends)."""

    def __init__(self, width: int, capacity: int = 4096):
        self._data = np.empty((capacity, width))
        self.n = 0

    def append(self, row) -> None:
        if self.n == len(self._data):
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
        self._data[self.n] = row
        self.n += 1

    @property
    def view(self) -> np.ndarray:
        return self._data[: self.n]


class OnlineEstimator:
    """State of one trial as it happens. Call add_sample for every F/T sample."""

    # Buffer columns: t, fx, fy, fz, px, py, pz, theta, tag_visible, tilt_age
    def __init__(self, geometry: PivotGeometry, config: OnlineConfig, meta: TrialMeta):
        self.geometry = geometry
        self.config = config
        self.meta = meta
        self._buf = _Buffer(10)
        self._push_dir = geometry.push_direction
        self._axis = geometry.axis
        self._pivot = geometry.pivot_point
        self.force = 0.0  # filtered push-direction force, N
        self.torque = 0.0  # filtered torque about the pivot axis, N m
        self.f_max = math.nan
        self._slow_force = 0.0  # the push force low-passed over tipping_tau_s, N
        self._slow_max = -math.inf  # its peak since contact, N
        self._peak_passed = False  # the slow force fell from its peak: F_max is final
        self._slow_tilt = math.nan  # the tilt low-passed over tipping_tau_s, rad
        # Welford's count, mean and sum of squares of the slow tilt out of contact.
        self._rest_n = 0
        self._rest_tilt = 0.0
        self._rest_m2 = 0.0
        # Welford's count, mean and sum of squares of the raw tag frames out of contact: a
        # frame's noise, which the eta floor keeps between the trigger and the watchdog.
        self._frame_n = 0
        self._frame_mean = 0.0
        self._frame_m2 = 0.0
        self._frame_last = math.nan
        self.contact = False
        self.contact_since = math.nan
        self.tipping = False
        self.retract = False
        self.retract_time = math.nan
        self._below_since = math.nan
        self._last_t = math.nan
        # Normal equations of tau = a cos(th) - b sin(th): sums of cc, cs, ss, c tau, s tau.
        self._ne = [0.0] * 5
        self._n_model = 0
        self._ne_clear = [0.0] * 5  # the same from clear_model_tilt on
        self._n_clear = 0
        self.theta = 0.0
        self.last_fit: Estimate | None = None
        # Force bias left after the tare, averaged while out of contact before the push and
        # removed from everything the trigger and the model see (not from the log: the
        # offline fit estimates it itself, before and after). A 0.05 N bias is most of
        # F_safe on a light object; uncorrected it moves the trigger and theta*.
        self._bias_sum = [0.0, 0.0, 0.0]
        self._bias_n = 0
        self.bias = (0.0, 0.0, 0.0)
        # Welford's sum of squares of the push-direction force out of contact (its mean is
        # the bias's push component): the noise SD.
        self._noise_m2 = 0.0
        # The fingertip's filtered velocity and acceleration in W, for the tool's inertia.
        self._tool_mass = float(meta.tool_mass or 0.0)
        self._p_last: tuple[float, float, float] | None = None
        self._vel = [0.0, 0.0, 0.0]
        self.accel = [0.0, 0.0, 0.0]
        # eta as applied: raised above config.eta by the envelope's floor (eta_floor); the
        # value when the retract fired is the one the log records.
        self.eta_applied = config.eta
        self.eta_floor = 0.0
        self._tilt_age = 0.0

    def __deepcopy__(self, memo) -> OnlineEstimator:
        """Shared, not copied. Drake copies a system's abstract state on every unrestricted
        update (500 Hz here); copying a growing log each time would make a trial quadratic
        in its length. The estimator is only ever advanced in place, in time order, so a
        cloned Context shares its log with the original: clone before simulating, not
        after, if two independent runs are wanted."""
        return self

    # -- per sample ----------------------------------------------------------------------
    def add_sample(
        self, t: float, F_W, p_W, theta: float, tag_visible: bool, tilt_age: float = 0.0
    ) -> None:
        """One F/T sample with the fingertip position and the latest tilt; tilt_age (s) is
        how old that tilt is (camera latency included), logged so the fit can date it."""
        fx, fy, fz = float(F_W[0]), float(F_W[1]), float(F_W[2])
        px, py, pz = float(p_W[0]), float(p_W[1]), float(p_W[2])
        visible = 1.0 if tag_visible else 0.0
        self._buf.append((t, fx, fy, fz, px, py, pz, theta, visible, tilt_age))
        dt = t - self._last_t if self._last_t == self._last_t else 0.0  # NaN-safe first
        self._last_t = t
        self._track_accel(dt, px, py, pz)
        if self._tool_mass > 0.0:
            m, a = self._tool_mass, self.accel
            fx, fy, fz = fx - m * a[0], fy - m * a[1], fz - m * a[2]
        if not self.contact and not self.retract:
            b, u = self._bias_sum, self._push_dir
            before = self.bias[0] * u[0] + self.bias[1] * u[1] + self.bias[2] * u[2]
            b[0], b[1], b[2] = b[0] + fx, b[1] + fy, b[2] + fz
            self._bias_n += 1
            n = self._bias_n
            self.bias = (b[0] / n, b[1] / n, b[2] / n)
            raw = fx * u[0] + fy * u[1] + fz * u[2]
            after = self.bias[0] * u[0] + self.bias[1] * u[1] + self.bias[2] * u[2]
            self._noise_m2 += (raw - before) * (raw - after)
        fx, fy, fz = fx - self.bias[0], fy - self.bias[1], fz - self.bias[2]
        c = self.config
        alpha = 1.0 - math.exp(-dt / c.force_tau_s) if dt > 0 else 1.0
        u = self._push_dir
        f_push = fx * u[0] + fy * u[1] + fz * u[2]
        # torque about the axis: axis . ((p - pivot) x F)
        rx, ry, rz = px - self._pivot[0], py - self._pivot[1], pz - self._pivot[2]
        e = self._axis
        tau = e[0] * (ry * fz - rz * fy) + e[1] * (rz * fx - rx * fz) + e[2] * (rx * fy - ry * fx)
        if c.friction_arm and theta == theta:
            # Remove the friction moment r f, f = F . t(theta), t = face direction upwards.
            f_t = math.cos(theta) * fz + math.sin(theta) * f_push
            tau -= c.friction_arm * f_t
        self.force += alpha * (f_push - self.force)
        beta = 1.0 - math.exp(-dt / c.tipping_tau_s) if dt > 0 else 1.0
        self._slow_force += beta * (f_push - self._slow_force)
        self.torque += alpha * (tau - self.torque)
        if tag_visible and theta == theta:
            self.theta = theta
            self._tilt_age = tilt_age
            if theta != self._frame_last and not self.contact and not self.retract:
                self._frame_n += 1
                delta = theta - self._frame_mean
                self._frame_mean += delta / self._frame_n
                self._frame_m2 += delta * (theta - self._frame_mean)
            self._frame_last = theta
            if self._slow_tilt == self._slow_tilt:
                self._slow_tilt += beta * (theta - self._slow_tilt)
            else:
                self._slow_tilt = theta
        if not self.contact and not self.retract and self._slow_tilt == self._slow_tilt:
            self._rest_n += 1
            delta = self._slow_tilt - self._rest_tilt
            self._rest_tilt += delta / self._rest_n
            self._rest_m2 += delta * (self._slow_tilt - self._rest_tilt)

        if not self.contact and self.force > c.contact_force and not self.retract:
            self.contact, self.contact_since = True, t
            self.f_max = self.force
        if not self.contact:
            return
        if not self._peak_passed:
            self.f_max = max(self.f_max, self.force)
            self._slow_max = max(self._slow_max, self._slow_force)
            if self._slow_force < self._slow_max - self._tipping_drop(beta):
                self._peak_passed = self.tipping = True
        if not self.tipping and self._slow_tilt > self.lift_off_tilt:
            self.tipping = True
        if self.tipping and not self.retract and tag_visible and theta >= c.min_model_tilt:
            cs, sn = math.cos(theta), math.sin(theta)
            terms = (cs * cs, cs * sn, sn * sn, cs * self.torque, sn * self.torque)
            ne = self._ne
            for k in range(5):
                ne[k] += terms[k]
            self._n_model += 1
            if theta >= c.clear_model_tilt:
                ne = self._ne_clear
                for k in range(5):
                    ne[k] += terms[k]
                self._n_clear += 1
        if self.retract:
            return
        if self.tipping and c.envelope is not None:
            self._raise_eta(dt, pz)
        in_contact_long = t - self.contact_since >= c.min_contact_s
        if self.tipping and in_contact_long and self.force <= self.f_safe:
            if self._below_since != self._below_since:
                self._below_since = t
            if t - self._below_since >= c.debounce_s:
                self.retract, self.retract_time = True, t
        else:
            self._below_since = math.nan

    def _track_accel(self, dt: float, px: float, py: float, pz: float) -> None:
        """Differences of the positions (dt s apart), each through a first-order low-pass:
        a few scalar operations a sample, where a scipy filter call per sample would cost
        more than the whole update."""
        p = (px, py, pz)
        last, self._p_last = self._p_last, p
        if last is None or not dt > 0.0:
            return
        k = 1.0 - math.exp(-dt / self.config.accel_tau_s)
        for i in range(3):
            v = self._vel[i] + k * ((p[i] - last[i]) / dt - self._vel[i])
            self.accel[i] += k * ((v - self._vel[i]) / dt - self.accel[i])
            self._vel[i] = v

    def _raise_eta(self, dt: float, pz: float) -> None:
        """eta_applied = max(eta, the envelope's floor for the current prediction, speed and
        force noise); the floor follows the prediction, so it is not latched."""
        theta_star = self.theta_star()
        if theta_star != theta_star or not dt > 0.0:
            return
        c = self.config
        u = self._push_dir
        speed = self._vel[0] * u[0] + self._vel[1] * u[1] + self._vel[2] * u[2]
        lever = max(pz - self._pivot[2], 1e-3)
        n = self._bias_n
        sd = math.sqrt(self._noise_m2 / (n - 1)) if n > 1 else 0.0
        alpha = 1.0 - math.exp(-dt / c.force_tau_s)
        noise = sd * math.sqrt(alpha / (2.0 - alpha)) / self.f_max if self.f_max > 0 else 0.0
        m = self._frame_n
        tilt_sd = math.sqrt(self._frame_m2 / (m - 1)) if m > 1 else 0.0
        floor = eta_floor(
            theta_star, speed, 1.0 / lever, c.envelope, noise, self._tilt_age, tilt_sd
        )
        self.eta_floor = min(floor, MAX_ETA_FLOOR)
        self.eta_applied = max(c.eta, self.eta_floor)

    def _tipping_drop(self, beta: float) -> float:
        """How far below its peak the slow force must fall to call tipping (N): the larger
        of min_drop of the peak and drop_sds SDs of the slow force's noise (white noise of
        SD s through a first-order low-pass of gain beta has SD s sqrt(beta / (2 - beta)))."""
        c = self.config
        n = self._bias_n
        sd = math.sqrt(self._noise_m2 / (n - 1)) if n > 1 else 0.0
        return max(c.min_drop * self._slow_max, c.drop_sds * sd * math.sqrt(beta / (2.0 - beta)))

    # -- derived quantities ---------------------------------------------------------------
    @property
    def lift_off_tilt(self) -> float:
        """Tilt (rad) that calls tipping: the slow tilt's mean at rest plus the larger of
        tilt_sds SDs of its noise there and min_tilt."""
        c = self.config
        n = self._rest_n
        sd = math.sqrt(self._rest_m2 / (n - 1)) if n > 1 else 0.0
        return self._rest_tilt + max(c.min_tilt, c.tilt_sds * sd)

    @property
    def f_safe(self) -> float:
        return self.eta_applied * self.f_max

    def model(self) -> tuple[float, float, bool]:
        """(a, b, valid) of tau = a cos(theta) - b sin(theta) from the tipping samples: those
        from clear_model_tilt on once they make a valid model, else all from min_model_tilt."""
        c = self.config
        clear = self._solve(self._ne_clear, self._n_clear, c.clear_model_tilt_sd)
        return clear if clear[2] else self._solve(self._ne, self._n_model, c.model_min_tilt_sd)

    def _solve(self, sums: list[float], n: int, min_tilt_sd: float) -> tuple[float, float, bool]:
        s_cc, s_cs, s_ss, s_ct, s_st = sums
        det = s_cc * s_ss - s_cs * s_cs
        if n < self.config.model_min_samples or det < (n * min_tilt_sd) ** 2:
            return math.nan, math.nan, False
        # [cc -cs; cs -ss] [a b]^T = [ct st]^T  (rows: sum c*(a c - b s), sum s*(a c - b s))
        a = (s_ct * s_ss - s_cs * s_st) / det
        b = (s_ct * s_cs - s_cc * s_st) / det
        return a, b, a > 0 and b > 0

    def theta_star(self) -> float:
        a, b, valid = self.model()
        return math.atan2(a, b) if valid else math.nan

    def lever(self) -> float:
        """Current torque per unit push force (m): turns the torque model into a force one."""
        return self.torque / self.force if self.force > 1e-6 else math.nan

    # -- the log and the full fit ------------------------------------------------------------
    def trial(self) -> Trial:
        d = self._buf.view
        visible = d[:, 8] > 0.5
        theta = np.where(visible, d[:, 7], np.nan)
        meta = self.meta
        if self.eta_applied > self.config.eta:
            extra = dict(meta.extra, eta_requested=self.config.eta)
            meta = replace(meta, eta=self.eta_applied, extra=extra)
        return Trial(
            t=d[:, 0].copy(),
            force=d[:, 1:4].copy(),
            p=d[:, 4:7].copy(),
            theta=theta,
            meta=meta,
            tag_visible=None if visible.all() else visible,
            tilt_age=d[:, 9].copy() if np.any(d[:, 9] != 0.0) else None,
        )

    def full_fit(self) -> Estimate:
        """The offline estimator on everything recorded so far."""
        self.last_fit = estimate(self.trial())
        return self.last_fit

    @property
    def n_samples(self) -> int:
        return self._buf.n
