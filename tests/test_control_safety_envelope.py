"""The safety envelope: the watchdog's margin covers the prediction and the stop, and the eta
floor keeps the eta trigger in front of it, offline and in the online estimator."""

import math
import subprocess
import sys

import numpy as np
import pytest

from tipdrake.control.safety_envelope import (
    EnvelopeConfig,
    eta_floor,
    stopping_tilt,
    trigger_gap,
    watchdog_margin,
)
from tipdrake.estimation.online import OnlineConfig, OnlineEstimator
from tipdrake.eta import validate_eta
from tipdrake.noise import TiltNoiseConfig
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial

ENV = EnvelopeConfig()
# The tag without zero offset or noise, so its tilt is the true one the gap is measured in.
STILL = TiltNoiseConfig(sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0, flip_prob=0.0)
# The toppled run: flashlight, theta* 15.13 deg, pushed 0.1524 m up at 5 mm/s.
FLASHLIGHT = SyntheticObject(0.336, 0.09656, 0.0261, 0.05, 0.1524, name="flashlight")


def test_stopping_tilt_is_the_latency_run_plus_the_braking_distance_over_the_lever():
    v, lever = 0.01, 0.2
    expected = (v * (ENV.latency_s + 0.03) + v * v / (2 * ENV.decel)) / lever
    assert stopping_tilt(v, 1 / lever, ENV, tilt_age=0.03) == pytest.approx(expected)
    assert stopping_tilt(-0.01, 1 / lever, ENV) == 0.0  # retracting: nothing to stop
    assert stopping_tilt(v, 1 / lever, ENV, tilt_age=math.inf) == stopping_tilt(v, 5.0, ENV)


def test_watchdog_margin_grows_with_the_prediction_and_the_speed():
    slow = watchdog_margin(math.radians(15), 0.005, 6.0, ENV)
    fast = watchdog_margin(math.radians(15), 0.02, 6.0, ENV)
    tall = watchdog_margin(math.radians(30), 0.005, 6.0, ENV)
    assert ENV.theta_margin < slow < fast and slow < tall
    assert tall - slow == pytest.approx(
        ENV.prediction_sds * ENV.theta_star_rel_sd * math.radians(15)
    )


def test_eta_floor_puts_the_trigger_a_margin_plus_its_lag_before_theta_star():
    theta_star, v, k = math.radians(15.13), 0.005, 1 / 0.1524
    floor = eta_floor(theta_star, v, k, ENV)
    lag = k * v * ENV.trigger_lag_s
    assert trigger_gap(theta_star, floor) == pytest.approx(
        watchdog_margin(theta_star, v, k, ENV) + lag
    )
    # The defect: at eta 0.02 the trigger left 0.3 deg, less than the stop and the margin.
    assert math.degrees(trigger_gap(theta_star, 0.02)) == pytest.approx(0.30, abs=0.01)
    assert 0.05 < floor < 0.1  # the paper's eta = 0.1 is never raised on this object
    assert eta_floor(theta_star, 0.02, k, ENV) > floor  # faster: more room to stop


def test_eta_floor_respects_force_noise_and_refuses_an_object_with_no_room():
    theta_star = math.radians(20)
    assert eta_floor(theta_star, 0.005, 5.0, ENV, force_noise_ratio=0.04) == pytest.approx(
        ENV.force_sds * 0.04
    )
    assert eta_floor(math.radians(0.5), 0.005, 5.0, ENV) == math.inf
    assert eta_floor(-0.1, 0.005, 5.0, ENV) == math.inf


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.2, 1.5, "x", None, math.nan])
def test_validate_eta_names_the_flag(bad):
    with pytest.raises(ValueError, match=r"^--eta "):
        validate_eta(bad, "--eta")


def test_validate_eta_passes_a_good_value_through():
    assert validate_eta("0.25") == 0.25


def _retract_tilt(trial, config: OnlineConfig) -> tuple[float, OnlineEstimator]:
    """The highest true tilt before the online estimator, fed the log, calls the retract."""
    est = OnlineEstimator(trial.meta.geometry(), config, trial.meta)
    for i in range(len(trial)):
        est.add_sample(trial.t[i], trial.force[i], trial.p[i], trial.theta[i], True)
        if est.retract:
            break
    return float(np.max(trial.theta[: i + 1])), est


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_online_estimator_raises_a_small_eta_to_the_floor(seed):
    """eta 0.02 on the flashlight: the online floor calls the retract at least the
    watchdog's margin before theta*, where eta alone would have waited until 0.3 deg."""
    trial = make_trial(FLASHLIGHT, SyntheticConfig(eta=0.02, tilt=STILL), seed=seed)
    theta_at_retract, est = _retract_tilt(trial, OnlineConfig(eta=0.02, friction_arm=0.013))
    assert est.retract
    # Called where, after the stop at 5 mm/s, the base margin is still left, even with the
    # prediction off by the 2 SDs the margin allows for.
    gap = FLASHLIGHT.theta_star - theta_at_retract
    assert gap > ENV.theta_margin + stopping_tilt(0.005, 1 / 0.1524, ENV), math.degrees(gap)
    assert 0.05 < est.eta_applied < 0.1
    raised = est.trial()
    assert raised.meta.eta == est.eta_applied
    assert raised.meta.extra["eta_requested"] == 0.02
    # Without the envelope, eta as given: eta F_max is 13 mN, inside the force noise, and
    # the push goes on towards theta*.
    late, _ = _retract_tilt(trial, OnlineConfig(eta=0.02, friction_arm=0.013, envelope=None))
    assert late > theta_at_retract + math.radians(0.2)


def test_online_estimator_keeps_an_eta_above_the_floor():
    trial = make_trial(FLASHLIGHT, SyntheticConfig(eta=0.1, tilt=STILL), seed=0)
    _, est = _retract_tilt(trial, OnlineConfig(eta=0.1, friction_arm=0.013))
    assert est.retract and est.eta_applied == 0.1
    assert "eta_requested" not in est.trial().meta.extra


@pytest.mark.parametrize("etas", ["0.1,1.2", "0.1,x", ","])
def test_reproduce_checks_its_etas_with_the_same_rule(tmp_path, etas):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "tipdrake.cli", "reproduce", "--etas", etas, "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "--etas" in run.stderr
    assert not out.exists()
