"""Lift-off from the data: the fit starts where the torque joins the rigid-edge line, not at
a fixed 1 deg, when the table still bears inside the pivot edge at low tilt."""

import math

import numpy as np
import pytest

import tipdrake.estimation.estimate as estimate_module
from tipdrake.estimation.estimate import estimate
from tipdrake.estimation.lift_off import lift_off_tilt
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial

MONITOR = SyntheticObject(5.04, 0.232, 0.06107, 0.12, 0.475, name="monitor")
FLOOR = math.radians(1.0)
LIFT_OFF = math.radians(2.5)


def _torque(theta, inset=0.0, sd=0.0, seed=0):
    a, b = 3.0, 11.4  # m g d, m g z_c of the monitor (N m)
    shrink = np.clip(1.0 - theta / LIFT_OFF, 0.0, None) ** 2
    noise = np.random.default_rng(seed).normal(0.0, sd, len(theta))
    return a * np.cos(theta) - b * np.sin(theta) - 49.4 * inset * shrink + noise


def test_a_bent_low_end_moves_the_cut_above_it():
    theta = np.linspace(0.0, math.radians(6.0), 600)
    tau = _torque(theta, inset=0.003, sd=0.002)
    cut = lift_off_tilt(theta, tau, [(0, len(theta))], FLOOR)
    assert math.radians(1.5) < cut <= math.radians(2.5)


def test_a_straight_line_keeps_the_floor():
    theta = np.linspace(0.0, math.radians(6.0), 600)
    for seed in range(5):
        tau = _torque(theta, sd=0.002, seed=seed)
        assert lift_off_tilt(theta, tau, [(0, len(theta))], FLOOR) == FLOOR


def _monitor(inset: float):
    cfg = SyntheticConfig(
        eta=0.65, lift_off_inset=inset, lift_off_tilt=math.radians(2.5), log_tilt_age=True
    )
    return make_trial(MONITOR, cfg, seed=1)


def test_a_rigid_edge_is_fitted_from_the_usual_cut():
    e = estimate(_monitor(0.0))
    assert e.ok and e.lift_off_tilt == pytest.approx(FLOOR)
    assert not any(n.startswith("lift-off") for n in e.notes)


def test_lift_off_is_found_and_left_out_of_the_fit(monkeypatch):
    trial = _monitor(0.004)
    e = estimate(trial)
    assert e.ok and math.radians(1.5) < e.lift_off_tilt < math.radians(2.6)
    assert any(n.startswith("lift-off: the torque lies below") for n in e.notes)
    assert e.to_json()["lift_off_tilt"] == e.lift_off_tilt
    monkeypatch.setattr(estimate_module, "lift_off_tilt", lambda th, tq, w, floor: floor)
    fixed = estimate(trial)
    worse = max(abs(v) for k, v in fixed.rel_error().items() if k != "theta_star")
    better = max(abs(v) for k, v in e.rel_error().items() if k != "theta_star")
    assert better < 0.5 * worse, (better, worse)
