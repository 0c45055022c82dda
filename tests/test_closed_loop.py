"""The whole experiment in Drake: no topple, the paper's accuracy, and every safety rule
ending the trial in a refused, stopped state (fault injection)."""

import dataclasses
import math

import pytest

from tipdrake.closed_loop import TrialConfig, check_feasibility
from tipdrake.estimation.online import OnlineConfig
from tipdrake.experiments import run_trial
from tipdrake.objects import models_dir
from tipdrake.station import LoadScenario


def _scenario(name: str):
    return LoadScenario(filename=str(models_dir() / "scenarios" / f"{name}.yaml"))


def _run(**kw):
    result, _, _ = run_trial(TrialConfig(**kw))
    return result


@pytest.mark.parametrize("name,eta", [("box", 0.1), ("monitor", 0.5)])
def test_mpc_trial_is_accurate_and_never_topples(name, eta):
    r = _run(scenario=_scenario(name), eta=eta, controller="mpc")
    assert r.status == "ok", r.reason
    assert not r.toppled and r.max_theta_true < r.theta_star_true
    rel = r.offline.rel_error()
    assert abs(rel["mass"]) <= 0.05 and abs(rel["z_c"]) <= 0.05
    # Online and offline share one code path: the same log gives the same numbers.
    assert r.online.combined.mass == pytest.approx(r.offline.combined.mass, rel=1e-9)
    assert r.trial.meta.truth["mass"] == pytest.approx(r.offline.truth["mass"])


def test_frozen_sensor_retracts_and_is_refused():
    r = _run(scenario=_scenario("box"), eta=0.1, controller="mpc", freeze_wrench_at=4.0)
    assert r.status == "refused" and "frozen" in r.reason
    assert not r.toppled and r.phase == "hold"


def test_sliding_object_retracts_and_is_refused():
    scenario = dataclasses.replace(_scenario("heart"), table_friction=0.1)
    config = TrialConfig(scenario=scenario, eta=0.1, controller="constant")
    if check_feasibility(config).feasible:
        pytest.fail("a 0.1 table friction should be predicted to slide")
    # Refused before anything moves...
    assert "slide" in check_feasibility(config).reason
    # ... and if pushed anyway (the friction estimate was wrong), the monitor stops it.
    result, _, _ = run_trial(config)
    assert result.status == "refused" and "slid" in result.reason
    assert not result.toppled


def test_eta_too_small_is_caught_by_the_theta_star_watchdog():
    """At eta = 0.001 the force trigger would fire too close to theta*. With the online eta
    floor turned off (it would raise eta: tests/test_closed_loop_envelope.py), the watchdog
    against the predicted theta* retracts first."""
    r = _run(
        scenario=_scenario("box"),
        eta=0.001,
        controller="constant",
        online=OnlineConfig(envelope=None),
    )
    assert r.status == "refused" and "toppling angle" in r.reason
    assert not r.toppled and r.max_theta_true < r.theta_star_true - math.radians(0.2)
