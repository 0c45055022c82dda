"""The pivot fit: a rigid body on the declared edge raises no warning; a rotation centre off
the declared pivot, a yaw and a tilted rotation axis each raise theirs, and a centre that
moves widens the interval until it covers the truth."""

import math

import numpy as np
import pytest

from tipdrake.estimation.estimate import estimate
from tipdrake.estimation.pivot_check import fit_pivot
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial
from tipdrake.vision.quaternion import from_rotvec

MONITOR = SyntheticObject(5.04, 0.232, 0.06107, 0.12, 0.475, name="monitor")


def _estimate(**effects):
    cfg = SyntheticConfig(eta=0.55, log_tilt_age=True, log_quaternion=True, **effects)
    return estimate(make_trial(MONITOR, cfg, seed=1))


def _covers(e) -> bool:
    c = e.combined
    return all(
        lo <= e.truth[k] <= hi for k, (lo, hi) in (("mass", c.mass_ci95), ("z_c", c.z_c_ci95))
    )


def test_a_rigid_body_on_its_edge_raises_no_warning():
    for obj in (MONITOR, SyntheticObject()):
        cfg = SyntheticConfig(eta=0.3, log_tilt_age=True, log_quaternion=True)
        e = estimate(make_trial(obj, cfg, seed=2))
        assert e.ok and e.warnings == [], [w.message for w in e.warnings]
        fit = e.to_json()["pivot_fit"]
        assert abs(fit["centre_shift"]) < 0.003 and abs(fit["yaw"]) < math.radians(0.1)
        assert fit["axis_error"] < math.radians(1.0)
        assert e.to_json()["warnings"] == []


def test_a_rotation_centre_off_the_pivot_is_warned_and_widens_the_interval():
    e = _estimate(pivot_drift=(0.016, -0.03))
    codes = [w.code for w in e.warnings]
    assert codes == ["rotation_centre_moves"]
    assert "from the declared pivot" in e.warnings[0].message
    rel = e.rel_error()
    assert abs(rel["mass"]) > 0.1  # the rigid-edge model is badly wrong here...
    assert _covers(e)  # ... and the interval says so


def test_yaw_is_warned():
    e = _estimate(pivot_drift=(0.016, 0.03), yaw_per_tilt=0.24)
    assert {"yaw", "rotation_centre_moves"} <= {w.code for w in e.warnings}
    assert _covers(e)


def test_a_tilted_rotation_axis_is_warned():
    """Quaternions of a rotation about an axis 10 deg off the declared one."""
    declared = np.array([0.0, 1.0, 0.0])
    tilted = np.array([math.sin(math.radians(10)), math.cos(math.radians(10)), 0.0])
    y = np.linspace(math.radians(1.0), math.radians(6.0), 60)
    quat = from_rotvec(np.outer(y, tilted))
    rest = np.array([1.0, 0.0, 0.0, 0.0])
    x, z, n = -0.1 * np.ones_like(y), 0.3 * np.ones_like(y), np.ones_like(y)
    fit = fit_pivot(y, x, z, n, 0.0, math.radians(1.0), quat, rest, declared)
    assert fit.axis_error == pytest.approx(math.radians(10), abs=1e-6)
    assert [w.code for w in fit.warnings if w.code == "pivot_axis"] == ["pivot_axis"]


def _tag_pose_trial(obj, seed: int = 2, **effects):
    cfg = SyntheticConfig(
        eta=0.3, log_tilt_age=True, log_quaternion=True, log_tag_position=True, **effects
    )
    return make_trial(obj, cfg, seed=seed)


def test_the_tag_position_locates_the_rotation_centre_at_the_pivot():
    for obj in (MONITOR, SyntheticObject()):
        trial = _tag_pose_trial(obj)
        e = estimate(trial)
        assert e.ok and e.warnings == [], [w.message for w in e.warnings]
        fit = e.to_json()["pivot_fit"]
        assert fit["point_error"] < 0.001 and fit["point_drift"] < 0.002
        np.testing.assert_allclose(fit["point"], trial.meta.pivot_point, atol=0.001)


def test_a_declared_pivot_off_the_edge_is_found_from_the_tag_pose():
    trial = _tag_pose_trial(SyntheticObject())
    true_pivot = trial.meta.pivot_point.copy()
    trial.meta.pivot_point = true_pivot + np.array([0.0, 0.0, 0.010])  # declared 10 mm high
    e = estimate(trial)
    assert "pivot_point" in [w.code for w in e.warnings]
    fit = e.pivot_fit
    assert abs(fit.point_error - 0.010) < 0.001
    np.testing.assert_allclose(fit.point[[0, 2]], true_pivot[[0, 2]], atol=0.001)
    assert _covers(e)
