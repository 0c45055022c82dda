"""OnlineEstimator's tipping call: after the force peak, and early enough for the MPC."""

import dataclasses
import math

import numpy as np
import pytest

from tipdrake.estimation.online import OnlineConfig, OnlineEstimator
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial

QUIET = WrenchNoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
STILL = TiltNoiseConfig(sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0, flip_prob=0.0)


def _tipping_time(trial, config: OnlineConfig | None = None, blind: bool = False) -> float:
    """When the online estimator, fed the log sample by sample, calls tipping (NaN: never).
    blind: the tag is never seen, so only the force can call it."""
    est = OnlineEstimator(trial.meta.geometry(), config or OnlineConfig(eta=0.65), trial.meta)
    fresh = np.zeros(len(trial), dtype=bool) if blind else trial.fresh
    theta = np.where(fresh, trial.theta, 0.0)
    for i in range(len(trial)):
        est.add_sample(trial.t[i], trial.force[i], trial.p[i], theta[i], fresh[i])
        if est.tipping:
            return float(trial.t[i])
    return float("nan")


def _push_force(trial) -> np.ndarray:
    return trial.force @ trial.meta.geometry().push_direction


@pytest.fixture(scope="module")
def truth():
    """The noiseless trial: when the push force peaks, and when it is 10 % below the peak
    (the old call, which held the MPC at the cautious speed for 2 deg on the heart)."""
    trial = make_trial(SyntheticObject(), SyntheticConfig(eta=0.65, wrench=QUIET, tilt=STILL))
    f = _push_force(trial)
    peak = int(np.argmax(f))
    drop10 = peak + int(np.argmax(f[peak:] < 0.9 * f[peak]))
    return trial, trial.t[peak], trial.t[drop10]


def test_noiseless_tipping_is_called_by_the_tilt_after_the_peak(truth):
    """With the tag seen, the tilt calls it, at min_tilt (plus the slow tilt's lag), while
    the force is still within 5 % of its peak; blind, the force's 5 % drop does."""
    trial, t_peak, t_drop10 = truth
    f = _push_force(trial)
    t_tilt = _tipping_time(trial)
    assert t_peak < t_tilt < t_drop10
    k = int(np.searchsorted(trial.t, t_tilt))
    assert math.radians(0.25) < trial.theta[k] < math.radians(0.5)
    assert f[k] > 0.95 * f.max()
    t_force = _tipping_time(trial, blind=True)
    assert t_tilt < t_force < t_drop10
    k = int(np.searchsorted(trial.t, t_force))
    assert f[k] < 0.95 * f.max()  # min_drop: 5 % below the peak (of the slower force)


@pytest.mark.parametrize(("force_sd", "tilt_sd"), [(0.03, 0.2), (0.09, 0.2), (0.03, 0.6)])
def test_noisy_tipping_is_called_after_the_peak(truth, force_sd, tilt_sd):
    """The default sensor noise, and three times its force or its tilt noise: never while
    the contact still loads."""
    _, t_peak, _ = truth
    for seed in range(3):
        cfg = SyntheticConfig(
            eta=0.65,
            wrench=WrenchNoiseConfig(force_sd=force_sd),
            tilt=TiltNoiseConfig(sd_deg=tilt_sd),
        )
        assert _tipping_time(make_trial(SyntheticObject(), cfg, seed=seed)) > t_peak


def test_the_tilt_call_stands_on_the_rest_tilt_and_keeps_f_max_tracking():
    """A tag that reads 0.5 deg at rest with 0.2 deg of noise a frame: the contact loads
    for a second without a call; the call comes once the tilt is clearly above its rest
    level; F_max still follows the force until the force itself turns."""
    rng = np.random.default_rng(0)
    meta = make_trial(SyntheticObject(), SyntheticConfig(eta=0.65, wrench=QUIET)).meta
    u = meta.geometry().push_direction
    p = np.asarray(meta.pivot_point) - 0.2 * u
    est = OnlineEstimator(meta.geometry(), OnlineConfig(eta=0.65), meta)
    dt, frame = 0.002, 1.0 / 30.0
    t = np.arange(0.0, 5.0, dt)
    force = np.interp(t, [0.0, 2.0, 3.5, 5.0], [0.0, 0.0, 1.0, 0.8])  # N, peaks at 3.5 s
    tilt_deg = np.interp(t, [0.0, 3.0, 4.0], [0.0, 0.0, 2.0])  # lifts at 3 s (unphysically)
    frames = np.floor(t / frame).astype(int)
    noise = rng.standard_normal(frames[-1] + 1) * 0.2
    measured = np.radians(0.5 + tilt_deg + noise[frames])
    called = math.nan
    for i, ti in enumerate(t):
        est.add_sample(ti, force[i] * u, p, measured[i], True)
        if est.tipping and math.isnan(called):
            called = ti
    # The bar: 6 SDs of the slow tilt's noise at rest, 0.55 deg above its mean here.
    assert math.degrees(est.lift_off_tilt) == pytest.approx(1.05, abs=0.1)
    assert 3.25 < called < 3.5  # the tilt passes the bar at 3.28 s; the low-pass lags
    assert est.f_max == pytest.approx(1.0, abs=0.01)


@pytest.mark.slow
def test_a_soft_contact_noise_does_not_fake_the_peak():
    """At 100 N/m the loading ramp takes 2.4 s, and noise dips below its running maximum:
    a bare 10 % drop of the 20 ms force called tipping right after contact. The slow force
    and its noise floor wait for the peak."""
    soft = SyntheticObject(k_contact=100.0)
    quiet = make_trial(soft, SyntheticConfig(eta=0.65, wrench=QUIET, tilt=STILL))
    t_peak = quiet.t[int(np.argmax(_push_force(quiet)))]
    bare = OnlineConfig(eta=0.65, min_drop=0.1, drop_sds=0.0, tipping_tau_s=0.02)
    early = 0
    for seed in range(3):
        trial = make_trial(soft, SyntheticConfig(eta=0.65), seed=seed)
        assert _tipping_time(trial) > t_peak
        early += _tipping_time(trial, bare) < t_peak - 1.0
    assert early >= 2


def test_the_tools_inertia_is_removed_from_the_force():
    """The F/T reads m_tool a as well: 16 mN for the 0.32 kg tool when the MPC brakes at
    0.05 m/s^2, a third of F_safe's margin on the heart. With the log's tool_mass the
    estimator removes it (but for the filters' lag of a few tens of ms after a step of the
    acceleration); without, it stays in the trigger's force."""
    base = make_trial(SyntheticObject(), SyntheticConfig(eta=0.65, wrench=QUIET, tilt=STILL)).meta
    u = base.geometry().push_direction
    t = np.arange(0.0, 1.4, 0.002)
    accel = np.select([t < 0.4, t < 0.6, t < 1.0], [0.0, 0.05, 0.0], -0.05)
    v = np.cumsum(accel) * 0.002
    p = np.asarray(base.pivot_point) - 0.2 * u + np.outer(np.cumsum(v) * 0.002, u)
    settled = ((t > 0.5) & (t < 0.6)) | (t > 1.1)
    for tool_mass in (0.32, None):
        meta = dataclasses.replace(base, tool_mass=tool_mass)
        est = OnlineEstimator(meta.geometry(), OnlineConfig(eta=0.65), meta)
        seen = []
        for i, ti in enumerate(t):
            est.add_sample(ti, 0.32 * accel[i] * u, p[i], 0.0, True)
            if settled[i]:
                seen.append(abs(est.force))
        if tool_mass:
            assert max(seen) < 0.001
        else:
            assert max(seen) > 0.01


def test_the_force_model_starts_at_the_fits_tilt_cut(truth):
    """The model is fitted from the offline fit's 1 deg cut on, where the table no longer
    bears inside the pivot edge, though tipping is called at 0.3 deg: its first valid
    prediction already has the toppling angle."""
    trial, _, _ = truth
    meta = trial.meta
    est = OnlineEstimator(meta.geometry(), OnlineConfig(eta=0.65), meta)
    for i in range(len(trial)):
        est.add_sample(trial.t[i], trial.force[i], trial.p[i], trial.theta[i], trial.fresh[i])
        if est.model()[2]:
            break
    assert est.tipping and trial.theta[i] >= math.radians(1.0)
    # 50 samples above the cut, 0.07 deg of tilt: the prediction is off by 1.0 %.
    assert est.theta_star() == pytest.approx(SyntheticObject().theta_star, rel=0.02)


def test_a_force_model_from_one_tilt_is_not_valid():
    """Samples of (nearly) one tilt leave the 2x2 solve near-singular: on a noisy heart run
    two camera frames of 1.23 and 1.24 deg predicted a toppling angle of 1.4 deg. The model
    waits for 0.1 deg of spread (SD) in its tilts, however many samples it has."""
    meta = make_trial(SyntheticObject(), SyntheticConfig(eta=0.65, wrench=QUIET)).meta
    u = meta.geometry().push_direction
    p = np.asarray(meta.pivot_point) - 0.05 * u + [0.0, 0.0, 0.2]  # pushed 0.2 m up
    est = OnlineEstimator(meta.geometry(), OnlineConfig(eta=0.65), meta)
    t = 0.0
    for _ in range(500):  # out of contact
        est.add_sample(t, 0.0 * u, p, 0.0, True)
        t += 0.002
    for _ in range(150):  # the contact loads
        est.add_sample(t, 0.9 * u, p, 0.0, True)
        t += 0.002
    for k in range(300):  # 0.6 s at two tilts, 1.23 and 1.24 deg; 5 mN less force at the second
        frame = k // 50 % 2
        est.add_sample(t, (0.9 - 0.005 * frame) * u, p, math.radians(1.23 + 0.01 * frame), True)
        t += 0.002
    # Without the spread rule: valid, a toppling angle of 3.9 deg.
    assert est.tipping and est._n_model > 250 and not est.model()[2]
    for k in range(300):  # the tilt moves on, 0.9 deg over 0.6 s, and the force falls
        tilt = 1.24 + 0.003 * k
        est.add_sample(t, 0.9 * (1.0 - (tilt - 1.24) / 20.0) * u, p, math.radians(tilt), True)
        t += 0.002
    assert est.model()[2]


def _theta_star_at_trigger(obj, cfg: SyntheticConfig, seed: int) -> float:
    """The online model's theta* when the retract fires, fed the trial sample by sample."""
    trial = make_trial(obj, cfg, seed=seed)
    est = OnlineEstimator(trial.meta.geometry(), OnlineConfig(eta=cfg.eta), trial.meta)
    for i in range(len(trial)):
        theta = trial.theta[i]
        est.add_sample(
            trial.t[i], trial.force[i], trial.p[i], theta if np.isfinite(theta) else 0.0,
            bool(trial.fresh[i]),
        )  # fmt: skip
        if est.retract:
            return est.theta_star()
    raise AssertionError("the retract never fired")


@pytest.mark.slow
def test_lift_off_does_not_fool_the_theta_star_prediction():
    """A base that bears 3 mm inside its edge until 2.5 deg (a real rig's, real-rig.md)
    bends the torque of the model's lowest samples; at the small eta where the watchdog
    matters, the prediction the watchdog works with when the retract fires stays within
    the envelope's allowance for it (2 SDs of 1 %) of the rigid base's, and not over theta*
    by more than 4 % (paper objects, three seeds each)."""
    objects = [
        SyntheticObject(name="box"),
        SyntheticObject(0.219, 0.098, 0.0436, 0.09, 0.18, name="heart"),
        SyntheticObject(0.336, 0.09656, 0.0261, 0.05, 0.173, name="flashlight"),
        SyntheticObject(5.04, 0.232, 0.06107, 0.12, 0.475, name="monitor"),
    ]
    lifted = dict(lift_off_inset=0.003, lift_off_tilt=math.radians(2.5))
    for obj in objects:
        for seed in range(3):
            rigid = _theta_star_at_trigger(obj, SyntheticConfig(eta=0.1), seed)
            lift = _theta_star_at_trigger(obj, SyntheticConfig(eta=0.1, **lifted), seed)
            assert (lift - obj.theta_star) / obj.theta_star < 0.04, (obj.name, seed)
            assert (lift - rigid) / obj.theta_star < 0.02, (obj.name, seed)
