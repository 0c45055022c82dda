"""Tilt from orientations without images: quaternion helpers, log conversion, the tracker."""

import math
import warnings

import numpy as np
import pytest

from tipdrake.vision import quaternion as quat
from tipdrake.vision.render import rotation_about_axis
from tipdrake.vision.tilt import (
    TiltTracker,
    TiltTrackerConfig,
    axis_in_camera,
    estimate_tilt_axis,
    line_of_sight_angle,
    theta_about_axis,
)

DEG = math.pi / 180


def _random_rotation(rng):
    return rotation_about_axis(rng.normal(size=3), rng.uniform(0, math.pi))


def test_quaternion_round_trips():
    rng = np.random.default_rng(0)
    R = np.array([_random_rotation(rng) for _ in range(20)])
    q = quat.from_matrix(R)
    np.testing.assert_allclose(quat.to_matrix(q), R, atol=1e-12)
    np.testing.assert_allclose(quat.to_matrix(-q), R, atol=1e-12)
    r = rng.normal(size=(20, 3)) * 0.5
    np.testing.assert_allclose(quat.to_rotvec(quat.from_rotvec(r)), r, atol=1e-12)
    tiny = np.array([[1e-14, -2e-14, 3e-14]])
    np.testing.assert_allclose(quat.to_rotvec(quat.from_rotvec(tiny)), tiny, rtol=1e-9)


def test_make_continuous_and_average_ignore_sign_flips():
    rng = np.random.default_rng(1)
    q = quat.from_rotvec(np.outer(np.linspace(0, 1, 30), [0.0, 1.0, 0.0]))
    flipped = q * rng.choice([-1.0, 1.0], size=(30, 1))
    continuous = quat.make_continuous(flipped)
    assert np.all(np.einsum("ij,ij->i", continuous[1:], continuous[:-1]) > 0)
    cluster = quat.from_rotvec(rng.normal(scale=0.01, size=(9, 3)) + [0.3, 0, 0])
    cluster_flipped = cluster * rng.choice([-1.0, 1.0], size=(9, 1))
    mean = quat.average(cluster_flipped)
    np.testing.assert_allclose(quat.to_rotvec(mean), [0.3, 0, 0], atol=0.01)
    assert quat.angle_between(mean, quat.average(cluster)) < 1e-9


def test_theta_about_axis_recovers_tilt_with_flips_and_any_rest():
    rng = np.random.default_rng(2)
    axis_W = np.array([0.6, 0.8, 0.0])
    R_WO_rest = _random_rotation(rng)
    theta_true = np.deg2rad(np.linspace(-5, 40, 50))
    q = np.array([quat.from_matrix(rotation_about_axis(axis_W, a) @ R_WO_rest) for a in theta_true])
    q *= rng.choice([-1.0, 1.0], size=(50, 1)) * rng.uniform(0.5, 2.0, size=(50, 1))
    rest = -quat.from_matrix(R_WO_rest)
    np.testing.assert_allclose(theta_about_axis(q, axis_W, rest), theta_true, atol=1e-12)
    # Default rest: the first sample.
    np.testing.assert_allclose(
        theta_about_axis(q, 5 * axis_W), theta_true - theta_true[0], atol=1e-12
    )
    assert theta_about_axis(np.zeros((0, 4)), axis_W).shape == (0,)


def test_theta_is_the_projection_not_the_norm():
    # 2 deg of tilt plus 1.5 deg of rotation about a perpendicular axis (pose noise, wobble).
    axis = np.array([0.0, 1.0, 0.0])
    R = rotation_about_axis(axis, 2 * DEG) @ rotation_about_axis([1.0, 0, 0], 1.5 * DEG)
    q = np.array([[1.0, 0, 0, 0], quat.from_matrix(R)])
    theta = theta_about_axis(q, axis)[1]
    assert abs(theta - 2 * DEG) < 0.02 * DEG
    assert np.linalg.norm(quat.to_rotvec(q[1])) > 2.4 * DEG


@pytest.mark.parametrize(
    "quats, axis, message",
    [
        (np.array([[1.0, 0, 0, 0], [0, 0, 0, 0]]), [0, 1, 0], "row 1"),
        (np.array([[1.0, 0, 0, 0], [np.nan, 0, 0, 0]]), [0, 1, 0], "row 1"),
        (np.array([[1.0, 0, 0, 0]]), [0, 0, 0], "axis_W"),
        (np.zeros((3, 3)), [0, 1, 0], "shape"),
    ],
)
def test_theta_about_axis_rejects_bad_input(quats, axis, message):
    with pytest.raises(ValueError, match=message):
        theta_about_axis(quats, np.array(axis, dtype=float))


def _config(**kw):
    return TiltTrackerConfig(axis_C=np.array([0.0, 0.0, 1.0]), **kw)


def _pose(theta, rng=None, noise=0.0):
    R = rotation_about_axis([0, 0, 1], theta)
    if rng is not None:
        R = R @ rotation_about_axis(rng.normal(size=3), noise)
    return R


def test_tracker_rest_average_then_theta_and_dropped_frames():
    rng = np.random.default_rng(3)
    tracker = TiltTracker(_config(rest_frames=5))
    dt = 1 / 30
    samples = [tracker.update(k * dt, _pose(0.0, rng, 0.1 * DEG)) for k in range(5)]
    assert [s.status for s in samples] == ["rest"] * 5
    assert all(s.visible and s.theta == 0.0 for s in samples)
    s = tracker.update(5 * dt, _pose(1 * DEG))
    assert s.status == "ok" and s.visible and abs(s.theta - 1 * DEG) < 0.1 * DEG
    # Dropped frames: not visible, theta held (not interpolated), age grows, last good kept.
    dropped = [tracker.update(k * dt, None) for k in (6, 7, 8)]
    assert all(d.status == "missing" and not d.visible for d in dropped)
    assert all(d.theta == s.theta and d.last_good_t == 5 * dt for d in dropped)
    np.testing.assert_allclose([d.age for d in dropped], [dt, 2 * dt, 3 * dt])
    back = tracker.update(9 * dt, _pose(1.5 * DEG))
    assert back.visible and back.age == 0.0 and abs(back.theta - 1.5 * DEG) < 0.1 * DEG


def test_tracker_before_any_detection_reports_infinite_age():
    s = TiltTracker(_config()).update(0.0, None)
    assert not s.visible and math.isnan(s.theta) and s.age == math.inf


def test_tracker_rejects_implausible_jumps_and_relocks_after_a_gap():
    tracker = TiltTracker(_config(rest_frames=1, max_rate=1.0, jump_tolerance=1 * DEG))
    tracker.update(0.0, _pose(0.0))
    assert tracker.update(0.1, _pose(3 * DEG)).status == "ok"  # 30 deg/s: plausible
    jump = tracker.update(0.133, _pose(25 * DEG))  # a misdecode: 22 deg in one frame
    assert jump.status == "outlier" and not jump.visible and jump.theta == pytest.approx(3 * DEG)
    assert jump.rotvec is not None  # the rejected pose is still reported for diagnosis
    # After 0.5 s without a good frame the bound (1 rad/s) admits a 20 deg change.
    assert tracker.update(0.6, _pose(20 * DEG)).status == "ok"


def test_tracker_rest_drops_an_outlier_frame():
    tracker = TiltTracker(_config(rest_frames=5))
    for k, a in enumerate([0.0, 0.0, 8 * DEG, 0.0, 0.0]):
        tracker.update(k * 0.03, _pose(a))
    assert quat.angle_between(tracker.state.q_rest, quat.from_matrix(np.eye(3))) < 1e-9
    assert tracker.update(0.2, _pose(2 * DEG)).theta == pytest.approx(2 * DEG)


def test_tracker_with_given_rest_pose_accepts_first_frame_at_any_tilt():
    R_rest = rotation_about_axis([0.3, 0.1, 1.0], 0.4)
    config = TiltTrackerConfig(axis_C=[0.0, 0.0, 1.0], rest_R_CT=R_rest)
    s = TiltTracker(config).update(1.0, rotation_about_axis([0, 0, 1], 20 * DEG) @ R_rest)
    assert s.status == "ok" and s.theta == pytest.approx(20 * DEG)


def test_tracker_warns_when_the_tilt_is_seen_out_of_plane():
    # Camera looking at the tag face-on, pivot axis across the line of sight: ambiguous rig.
    config = TiltTrackerConfig(axis_C=[1.0, 0.0, 0.0], rest_frames=1)
    with pytest.warns(UserWarning, match="out of plane"):
        TiltTracker(config).update(0.0, np.eye(3), p_CT=np.array([0.0, 0.0, 0.6]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        TiltTracker(_config(rest_frames=1)).update(0.0, np.eye(3), np.array([0.0, 0.0, 0.6]))
    assert line_of_sight_angle([0, 0, 1], [0.1, 0, 0.6]) == pytest.approx(math.atan(0.1 / 0.6))


def test_estimate_tilt_axis_from_noisy_rotations():
    rng = np.random.default_rng(4)
    axis = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    theta = np.deg2rad(np.linspace(0, 30, 200))
    r = np.outer(theta, axis) + rng.normal(scale=0.3 * DEG, size=(200, 3))
    est = estimate_tilt_axis(r, reference_axis=[0, 0, 1])
    assert math.degrees(math.acos(est.axis @ axis)) < 0.5
    assert est.angle_to_reference == pytest.approx(math.acos(axis[2]), abs=0.5 * DEG)
    assert est.span > 29 * DEG and est.off_axis_rms < 0.6 * DEG
    assert estimate_tilt_axis(-r).axis @ axis < 0  # no reference: oriented so mean theta >= 0
    # A rest pose off by 3 deg out of plane (a frontal tag's ambiguity) shifts every vector.
    shifted = estimate_tilt_axis(r + np.array([3.0, -2.0, 0.0]) * DEG)
    assert math.degrees(math.acos(shifted.axis @ axis)) < 0.5
    with pytest.raises(ValueError, match="needs at least"):
        estimate_tilt_axis(r[:5])  # 0.6 deg of tilt


def test_axis_in_camera():
    R_WC = rotation_about_axis([1.0, 0, 0], -math.pi / 2)  # camera z along world +y
    np.testing.assert_allclose(axis_in_camera([0, 1, 0], R_WC), [0, 0, 1], atol=1e-12)


def test_tracker_rest_tolerates_out_of_plane_flips():
    # A frontal tag's pose flips between two solutions a few degrees apart out of plane.
    tracker = TiltTracker(_config(rest_frames=5))
    for k, out_of_plane in enumerate([-3.0, 0.0, 3.0, -3.0, 3.0]):
        flip = rotation_about_axis([1.0, 0.0, 0.0], out_of_plane * DEG)
        tracker.update(k * 0.03, flip @ _pose(0.01 * DEG * k))
    assert tracker.state.q_rest is not None
    assert abs(tracker.update(0.2, _pose(4 * DEG)).theta - 4 * DEG) < 0.05 * DEG
