"""Tipping mechanics: the closed form against the 3-D model, onset modes, push height."""

import numpy as np
import pytest

from tipdrake import mechanics as mech


def _geometry(yaw: float, d: float = 0.05, lateral: float = 0.0) -> mech.PivotGeometry:
    axis = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    push = np.cross(axis, [0, 0, 1])
    pivot = np.array([0.4, -0.2, 0.01])
    com_xy = (pivot - d * push + lateral * axis)[:2]
    return mech.PivotGeometry(pivot, axis, com_xy)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_closed_form_matches_3d_torque_balance(yaw):
    geo = _geometry(yaw, d=0.046, lateral=0.03)
    assert geo.d == pytest.approx(0.046)
    theta = np.linspace(0, 0.6, 13)
    closed = mech.restoring_torque(theta, 0.658, 0.146, geo.d, geo.gravity)
    full = mech.restoring_torque_3d(geo, theta, 0.658, 0.146)
    np.testing.assert_allclose(full, closed, atol=1e-12)
    # Zero exactly at theta*.
    ts = mech.theta_star(geo.d, 0.146)
    assert mech.restoring_torque(ts, 0.658, 0.146, geo.d, 9.81) == pytest.approx(0, abs=1e-12)
    assert mech.geometric_z_c(geo.d, ts) == pytest.approx(0.146)


def test_pivot_torque_of_horizontal_push_is_force_times_height():
    geo = _geometry(0.3)
    h = 0.28
    p = geo.pivot_point + np.array([0, 0, h]) - 0.09 * geo.push_direction
    F = 2.0 * geo.push_direction
    assert mech.pivot_torque(geo, p, F) == pytest.approx(2.0 * h)
    # Tipping sense: that push tips the object about +axis (positive theta).
    down = np.array([0, 0, -1.0])
    assert mech.pivot_torque(geo, p, down) == pytest.approx(-0.09)


def test_tilt_from_contact_inverts_the_face_geometry():
    w, r, h = 0.09, 0.013, 0.28
    for theta in (0.0, 0.1, 0.3):
        x = (h * np.sin(theta) - (w + r)) / np.cos(theta)  # ball centre on the rotated face
        assert mech.tilt_from_contact(x, h, w + r) == pytest.approx(theta, abs=1e-12)


def test_onset_modes_and_min_push_height():
    kw = dict(mass=0.658, d=0.0462, face_offset=0.0924, mu_table=0.5, mu_finger=0.4)
    h_min = mech.min_push_height(kw["d"], kw["face_offset"], kw["mu_table"], kw["mu_finger"])
    at = mech.onset_verdict(push_height=h_min, margin=1.0, **kw)
    assert at.f_tip == pytest.approx(at.f_slide, rel=1e-9)  # the boundary is where they meet
    high = mech.onset_verdict(push_height=0.28, **kw)
    assert high.feasible and high.mode == "tip" and high.f_tip < high.f_slide
    low = mech.onset_verdict(push_height=0.08, **kw)
    assert not low.feasible and low.mode == "slide" and "push higher" in low.reason
    wedged = mech.onset_verdict(push_height=0.03, **kw)
    assert not wedged.feasible and wedged.mode == "impossible"
    capped = mech.onset_verdict(push_height=0.28, force_limit=0.5, **kw)
    assert not capped.feasible and "force limit" in capped.reason


def test_finger_friction_raises_tipping_force():
    no_friction = mech.tip_onset_force(1.0, 0.05, 0.2, 0.1, 0.0, 9.81)
    friction = mech.tip_onset_force(1.0, 0.05, 0.2, 0.1, 0.5, 9.81)
    assert no_friction == pytest.approx(9.81 * 0.05 / 0.2)
    assert friction == pytest.approx(9.81 * 0.05 / 0.15)


def test_geometry_rejects_degenerate_axes():
    with pytest.raises(ValueError, match="zero length"):
        mech.PivotGeometry(np.zeros(3), np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="horizontal"):
        mech.PivotGeometry(np.zeros(3), np.array([0, 1.0, 1.0]), np.zeros(2))
