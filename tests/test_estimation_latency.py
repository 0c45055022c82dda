"""The tag's latency, calibrated from the data when the log does not carry tilt_age: within
10 ms of the truth on real-rig trials of 30-150 ms, and the frames dated with it."""

import dataclasses

import numpy as np
import pytest

from tipdrake.estimation.estimate import estimate
from tipdrake.estimation.latency import calibrate_latency
from tipdrake.synthetic import (
    RealRigArm,
    RealRigTag,
    SyntheticConfig,
    SyntheticObject,
    make_trial,
    random_object,
    real_rig_config,
)

OBJECTS = [
    SyntheticObject(name="box"),
    SyntheticObject(0.219, 0.098, 0.0436, 0.09, 0.18, name="heart"),
    SyntheticObject(0.336, 0.09656, 0.0261, 0.05, 0.173, name="flashlight"),
    SyntheticObject(5.04, 0.232, 0.06107, 0.12, 0.475, name="monitor"),
]
LATENCIES = [0.03, 0.06, 0.09, 0.12, 0.15]


def _rig_trial(obj, latency_s: float, seed: int, eta: float = 0.5, logged: bool = False):
    rng = np.random.default_rng(seed)
    tag = RealRigTag(latency_s=(latency_s, latency_s), log_latency=logged)
    return make_trial(obj, real_rig_config(rng, tag, SyntheticConfig(eta=eta)), seed=seed)


@pytest.fixture(scope="module")
def calibrated():
    """(truth, estimate) over the paper's objects and random ones, 30-150 ms."""
    rng = np.random.default_rng(7)
    objects = OBJECTS + [random_object(rng) for _ in range(6)]
    out = []
    for i, obj in enumerate(objects):
        for k in (0, 1):
            latency = LATENCIES[(i + 2 * k) % len(LATENCIES)]
            out.append((latency, estimate(_rig_trial(obj, latency, seed=10 * i + k))))
    return out


@pytest.mark.slow
def test_calibrated_latency_is_within_10_ms_of_the_truth(calibrated):
    errors = [e.tilt_latency_s - truth for truth, e in calibrated if e.ok]
    assert len(errors) == len(calibrated)
    assert max(abs(err) for err in errors) < 0.010, np.round(np.array(errors) * 1e3, 1)
    assert {truth for truth, _ in calibrated} == set(LATENCIES)


@pytest.mark.slow
def test_dated_frames_let_the_kinematic_tilt_be_used(calibrated):
    for _, e in calibrated:
        assert e.series["tilt_source"] == "kinematic", e.notes
        assert any(n.startswith("tag latency not logged: calibrated at") for n in e.notes)


@pytest.mark.slow
def test_the_calibrated_estimate_matches_the_logged_one():
    for obj in OBJECTS[:3]:
        undated = estimate(_rig_trial(obj, 0.12, seed=3))
        logged = estimate(_rig_trial(obj, 0.12, seed=3, logged=True))
        assert not any(n.startswith("tag latency") for n in logged.notes)
        assert logged.tilt_latency_s == pytest.approx(0.12, abs=0.002)
        for name in ("mass", "z_c"):
            a, b = getattr(undated.combined, name), getattr(logged.combined, name)
            assert a == pytest.approx(b, rel=3e-3), (obj.name, name)


def test_no_latency_is_claimed_without_a_change_of_tipping_direction():
    trial = _rig_trial(OBJECTS[0], 0.1, seed=1)
    t = trial.t
    push_only = (t > 2.0) & (t < 4.0)  # inside the push: the tilt only rises
    x = trial.p[:, 0] - 0.66
    z = trial.p[:, 2]
    n = np.linalg.norm(trial.force, axis=1)
    fresh = np.flatnonzero(np.isfinite(trial.theta) & push_only)
    assert calibrate_latency(t[fresh], trial.theta[fresh], t, x, z, n, -0.105, 0.0) is None
    assert calibrate_latency(t[:5], trial.theta[:5], t, x, z, n, -0.105, 0.0) is None


def test_real_rig_config_draws_the_measured_ranges():
    rng = np.random.default_rng(0)
    configs = [real_rig_config(rng) for _ in range(50)]
    latencies = [c.tilt.latency_s for c in configs]
    sds = [c.tilt.sd_deg for c in configs]
    assert 0.085 <= min(latencies) and max(latencies) <= 0.130
    assert 0.02 <= min(sds) and max(sds) <= 0.03
    assert all(not c.log_tilt_age for c in configs)
    assert configs[0].tilt.drop_prob == pytest.approx(1 - 25 / 30)
    assert dataclasses.replace(configs[0], eta=0.3).tilt == configs[0].tilt


def test_real_rig_config_draws_a_camera_off_the_pivot_axis_and_a_yielding_arm():
    rng = np.random.default_rng(1)
    configs = [real_rig_config(rng, arm=RealRigArm()) for _ in range(50)]
    angles = np.rad2deg([c.tag_axis_misalignment for c in configs])
    yields = [c.arm_compliance for c in configs]
    assert 3.0 <= angles.min() and angles.max() <= 11.0 and np.ptp(angles) > 5.0
    assert 0.0 <= min(yields) and max(yields) <= 1.7e-3 and np.ptp(yields) > 1e-3
    assert SyntheticConfig().tag_axis_misalignment == 0.0
    assert SyntheticConfig().arm_compliance == 0.0


@pytest.mark.slow
def test_a_tracker_off_the_pivot_axis_neither_lengthens_the_latency_nor_scales_the_fit():
    """An 11 deg misalignment reads the tilt 1.8 % low. Without the scale in the fits it
    passed for a longer latency and set the kinematic tilt's constants, which moved z_c by
    about as much; fitted, the scale comes out as cos(11 deg)."""
    for obj in OBJECTS[:3]:
        rng = np.random.default_rng(4)
        tag = RealRigTag(latency_s=(0.1, 0.1), axis_misalignment_deg=(11.0, 11.0))
        skewed = estimate(make_trial(obj, real_rig_config(rng, tag, SyntheticConfig()), seed=4))
        rng = np.random.default_rng(4)
        tag = RealRigTag(latency_s=(0.1, 0.1), axis_misalignment_deg=(0.0, 0.0))
        square = estimate(make_trial(obj, real_rig_config(rng, tag, SyntheticConfig()), seed=4))
        assert skewed.ok and skewed.series["tilt_source"] == "kinematic", skewed.notes
        assert abs(skewed.tilt_latency_s - 0.1) < 0.010, obj.name
        assert skewed.tilt_scale == pytest.approx(np.cos(np.deg2rad(11.0)), abs=0.006)
        assert square.tilt_scale == pytest.approx(1.0, abs=0.006)
        for name in ("mass", "z_c"):
            a, b = getattr(skewed.combined, name), getattr(square.combined, name)
            assert a == pytest.approx(b, rel=4e-3), (obj.name, name)


@pytest.mark.slow
def test_an_arm_that_yields_stays_inside_the_interval():
    """The loading ramp measures the face's and the arm's compliance together; the tag
    tells them apart (the arm's yield follows the push force, which friction turns away
    from the normal one in opposite senses on the push and the retract), and the lever
    moves with the ball. At the most yielding arm measured (1.7 mm/N), over 20 random
    objects, the intervals cover the mass and z_c in 90 % of trials, less one."""
    covered = np.zeros(2, int)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        obj = random_object(rng)
        base = SyntheticConfig(eta=0.5, arm_compliance=1.7e-3)
        e = estimate(make_trial(obj, real_rig_config(rng, base=base), seed=seed))
        assert e.ok, e.reason
        c = e.combined
        covered += [
            lo <= e.truth[k] <= hi for k, (lo, hi) in (("mass", c.mass_ci95), ("z_c", c.z_c_ci95))
        ]
    assert covered[0] >= 17 and covered[1] >= 17, covered


@pytest.mark.slow
def test_the_arm_yield_is_told_from_the_face_compliance():
    """A stiff arm reads as a small yield and a 1.7 mm/N one as about that (the paper's
    three light objects, four draws of a real rig's tag each; the face's own compliance is
    0.33 mm/N, which the loading ramp cannot split from the arm's)."""
    objects = OBJECTS[:3]
    medians = []
    for compliance in (0.0, 1.7e-3):
        fitted = []
        for obj in objects:
            for seed in range(4):
                rng = np.random.default_rng(seed)
                base = SyntheticConfig(eta=0.5, arm_compliance=compliance)
                e = estimate(make_trial(obj, real_rig_config(rng, base=base), seed=seed))
                assert e.ok, e.reason
                fitted.append(e.to_json()["arm_yield"])
        medians.append(float(np.median(fitted)))
    assert medians[0] < 0.5e-3 and 1.2e-3 < medians[1] < 2.4e-3, medians
