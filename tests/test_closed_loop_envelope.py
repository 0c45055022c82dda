"""A small eta in Drake: raised before motion where the object is known, and online where it
is not, so the push ends in a retract and the object never topples.

The scenario is the one that toppled at eta 0.02 (flashlight, table friction 0.645, finger
0.444, pushed at 0.1524 m; constant speed, truth tilt, seed 16): the theta* watchdog then
fired at 15.3 deg against a predicted 15.7, past the true 15.13, and the object fell.
"""

import math

import pytest

from tipdrake.closed_loop import TrialConfig, check_eta
from tipdrake.experiments import run_trial
from tipdrake.station import LoadScenario

TOPPLED = (
    "object: flashlight\ntable_friction: 0.645\nfingertip_friction: 0.444\npush_height: 0.1524\n"
)


def _config(eta: float) -> TrialConfig:
    scenario = LoadScenario(data=TOPPLED)
    return TrialConfig(scenario=scenario, eta=eta, controller="constant", tilt="truth", seed=16)


def test_eta_below_the_floor_is_raised_before_motion_with_a_note():
    verdict = check_eta(_config(0.02))
    assert 0.05 < verdict.eta < 0.12 and verdict.eta == verdict.floor
    assert verdict.note.startswith("eta 0.02 raised to ")
    assert "flashlight (theta* 15.1 deg) at 5.0 mm/s" in verdict.note
    kept = check_eta(_config(0.2))
    assert kept.eta == 0.2 and not kept.note and not kept.refused


def test_the_toppled_run_now_retracts_in_time_with_the_online_floor_alone():
    """run_trial does not apply check_eta: this is the hardware path, where only the
    online estimator's floor knows the object."""
    result, td, simulator = run_trial(_config(0.02))
    assert not result.toppled
    margin = result.theta_star_true - result.max_theta_true
    assert margin > math.radians(0.3), math.degrees(margin)
    assert result.fault == ""  # the retract was the trigger's, not the watchdog's abort
    est = td.estimator.estimator(td.estimator.GetMyContextFromRoot(simulator.get_context()))
    assert 0.05 < est.eta_applied < 0.12
    assert result.trial.meta.extra["eta_requested"] == pytest.approx(0.02)
    assert any(n.startswith("eta raised from 0.02 to ") for n in result.offline.notes)
    assert result.status == "ok", result.reason
    rel = result.offline.rel_error()
    assert max(abs(rel["mass"]), abs(rel["z_c"])) < 0.03
