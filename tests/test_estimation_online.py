"""OnlineEstimator's tipping call: after the force peak, and early enough for the MPC."""

import dataclasses

import numpy as np
import pytest

from tipdrake.estimation.online import OnlineConfig, OnlineEstimator
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial

QUIET = WrenchNoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
STILL = TiltNoiseConfig(sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0, flip_prob=0.0)


def _tipping_time(trial, config: OnlineConfig | None = None) -> float:
    """When the online estimator, fed the log sample by sample, calls tipping (NaN: never)."""
    est = OnlineEstimator(trial.meta.geometry(), config or OnlineConfig(eta=0.65), trial.meta)
    fresh = trial.fresh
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


def test_noiseless_tipping_is_called_after_the_peak_before_a_10_percent_drop(truth):
    trial, t_peak, t_drop10 = truth
    t_tip = _tipping_time(trial)
    assert t_peak < t_tip < t_drop10
    f = _push_force(trial)
    k = int(np.searchsorted(trial.t, t_tip))
    assert f[k] < 0.95 * f.max()  # min_drop: 5 % below the peak (of the slower force)


@pytest.mark.parametrize("force_sd", [0.03, 0.09])
def test_noisy_tipping_is_called_after_the_peak(truth, force_sd):
    """The default sensor noise and three times it: never while the contact still loads."""
    _, t_peak, _ = truth
    for seed in range(3):
        cfg = SyntheticConfig(eta=0.65, wrench=WrenchNoiseConfig(force_sd=force_sd))
        assert _tipping_time(make_trial(SyntheticObject(), cfg, seed=seed)) > t_peak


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
