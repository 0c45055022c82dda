"""Tilt from rendered tag images: the paper's rig (camera looking along the pivot axis),
a 4 cm tag36h11 at 0.6 m, fx = fy = 1000 px, with blur and sensor noise."""

import math

import numpy as np
import pytest

from tipdrake.vision.detection import TagDetector, to_gray
from tipdrake.vision.intrinsics import CameraIntrinsics
from tipdrake.vision.render import render_target as render
from tipdrake.vision.render import rotation_about_axis, tag36h11_target, tilted_pose
from tipdrake.vision.tilt import TiltTracker, TiltTrackerConfig, estimate_tilt_axis

DEG = math.pi / 180
CAMERA = CameraIntrinsics(640, 480, 1000.0, 1000.0, 319.5, 239.5)
TAG_SIZE = 0.04
TAG = tag36h11_target(TAG_SIZE, tag_id=0)
TILTS_DEG = [0, 1, 2, 3, 5, 7.5, 10, 12.5, 15, 17.5, 20, 22.5, 25, 27.5, 30]


def _rig(yaw_deg: float, pitch_deg: float):
    """Tag on the object's side face, its normal along the pivot axis; the camera ~0.6 m
    away looks along that axis, off by yaw/pitch. The pivot (the far bottom edge) is 10 cm
    below and 5 cm beside the tag centre. Returns R_CT0, p_CT0, axis_C, p_C_pivot."""
    R_CT0 = rotation_about_axis([0, 1, 0], yaw_deg * DEG) @ rotation_about_axis(
        [1, 0, 0], pitch_deg * DEG
    )
    p_CT0 = np.array([0.03, -0.02, 0.6])
    axis_C = R_CT0[:, 2]
    return R_CT0, p_CT0, axis_C, p_CT0 + R_CT0 @ [0.05, 0.10, 0.0]


@pytest.mark.parametrize("yaw_deg, pitch_deg", [(0.0, 0.0), (20.0, -10.0)])
def test_rendered_tilts_recovered_within_0p3_deg_and_axis_within_2_deg(yaw_deg, pitch_deg):
    rng = np.random.default_rng(11)
    R_CT0, p_CT0, axis_C, pivot = _rig(yaw_deg, pitch_deg)
    detector = TagDetector(CAMERA, TAG_SIZE)
    # The configured pivot axis is what the rig designer believes: the optical axis.
    configured_axis = np.array([0.0, 0.0, 1.0])
    tracker = TiltTracker(TiltTrackerConfig(axis_C=axis_C, rest_frames=5))
    t = 0.0
    for _ in range(5):  # at rest
        d = detector.find(render(TAG, CAMERA, R_CT0, p_CT0, rng=rng), 0)
        assert tracker.update(t, d.R_CT, d.p_CT).status == "rest"
        t += 1 / 30
    errors, rotvecs = [], []
    for tilt in TILTS_DEG:
        R, p = tilted_pose(R_CT0, p_CT0, axis_C, pivot, tilt * DEG)
        d = detector.find(render(TAG, CAMERA, R, p, rng=rng), 0)
        assert d is not None, f"tag not found at {tilt} deg"
        t += 0.5  # a slow push: plausible rate
        s = tracker.update(t, d.R_CT, d.p_CT)
        assert s.status == "ok"
        errors.append(math.degrees(s.theta) - tilt)
        rotvecs.append(s.rotvec)
    assert max(abs(e) for e in errors) < 0.3, errors
    est = estimate_tilt_axis(np.array(rotvecs), reference_axis=configured_axis)
    assert math.degrees(math.acos(est.axis @ axis_C)) < 2.0
    true_offset = math.degrees(math.acos(axis_C @ configured_axis))
    assert abs(math.degrees(est.angle_to_reference) - true_offset) < 2.0


def test_tag_out_of_view_and_blank_frames_are_reported_not_filled_in():
    rng = np.random.default_rng(12)
    R_CT0, p_CT0, axis_C, _ = _rig(0.0, 0.0)
    detector = TagDetector(CAMERA, TAG_SIZE)
    tracker = TiltTracker(TiltTrackerConfig(axis_C=axis_C, rest_frames=2))
    frames = [
        render(TAG, CAMERA, R_CT0, p_CT0, rng=rng),
        render(TAG, CAMERA, R_CT0, p_CT0, rng=rng),
        render(TAG, CAMERA, R_CT0, p_CT0 + [0.25, 0.0, 0.0], rng=rng),  # left the view
        render(TAG, CAMERA, R_CT0, p_CT0 + [0.17, 0.0, 0.0], rng=rng),  # half out: no decode
        np.full((480, 640), 128, np.uint8),  # dropped frame delivered blank
        render(TAG, CAMERA, R_CT0, p_CT0, rng=rng),
    ]
    samples = []
    for k, frame in enumerate(frames):
        d = detector.find(frame, 0)
        samples.append(tracker.update(k / 30, None if d is None else d.R_CT))
    assert [s.status for s in samples] == ["rest", "rest", "missing", "missing", "missing", "ok"]
    assert [s.visible for s in samples] == [True, True, False, False, False, True]
    np.testing.assert_allclose([s.age for s in samples[2:5]], np.array([1, 2, 3]) / 30)
    assert all(s.last_good_t == pytest.approx(1 / 30) for s in samples[2:5])


def test_wrong_tag_id_is_not_the_tag():
    image = render(tag36h11_target(TAG_SIZE, tag_id=7), CAMERA, np.eye(3), [0.0, 0.0, 0.6])
    detector = TagDetector(CAMERA, TAG_SIZE)
    assert [d.tag_id for d in detector.detect(image)] == [7]
    assert detector.find(image, 0) is None


def test_pose_position_and_corner_convention():
    """Corners in OpenCV's pixel convention, so the tag centre is unbiased (no half pixel)."""
    rng = np.random.default_rng(13)
    detector = TagDetector(CAMERA, TAG_SIZE)
    lateral = []
    for _ in range(6):
        p = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.06, 0.06), rng.uniform(0.5, 0.7)])
        d = detector.find(render(TAG, CAMERA, np.eye(3), p, rng=rng), 0)
        # Out-of-plane orientation of a frontal tag is weakly observed: degrees, not less.
        np.testing.assert_allclose(d.R_CT, np.eye(3), atol=0.07)
        lateral.append(d.p_CT[:2] - p[:2])
        assert abs(d.p_CT[2] - p[2]) < 0.01 * p[2]
        assert d.reprojection_error_px < 0.5
    # Half a pixel at 0.6 m would be 0.3 mm; the bias must be well below that.
    assert np.all(np.abs(np.mean(lateral, axis=0)) < 1e-4)


def test_to_gray_accepts_drake_rgba_and_rejects_other_types():
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., :3] = 200
    assert to_gray(rgba).shape == (4, 5) and to_gray(rgba)[0, 0] == 200
    with pytest.raises(ValueError):
        to_gray(np.zeros((4, 5), np.float32))


def test_search_near_last_corners_matches_full_search_and_falls_back():
    rng = np.random.default_rng(14)
    detector = TagDetector(CAMERA, TAG_SIZE)
    R, p = tilted_pose(np.eye(3), [0.03, -0.02, 0.6], [0, 0, 1], [0.08, 0.08, 0.6], 12 * DEG)
    image = render(TAG, CAMERA, R, p, rng=rng)
    full = detector.find(image, 0)
    near = detector.find(image, 0, near_px=full.corners_px + [3.0, -2.0])  # it moved a bit
    np.testing.assert_allclose(near.corners_px, full.corners_px, atol=0.3)
    elsewhere = np.array([[20.0, 20.0], [40.0, 20.0], [40.0, 40.0], [20.0, 40.0]])
    fallback = detector.find(image, 0, near_px=elsewhere)
    np.testing.assert_allclose(fallback.corners_px, full.corners_px, atol=1e-9)
