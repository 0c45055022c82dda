"""The kinematic tilt's fit to the tag: the tag's scale is fitted where a tracker off the
pivot axis explains it (it reads low), and held at 1 where nothing does (it reads high)."""

import numpy as np
import pytest

from tipdrake.estimation.tilt import refine_tilt

STANDOFF = 0.012  # m, c
COMPLIANCE = 2e-4  # m/N, k
RHO = 0.15  # m, the ball centre's distance from the pivot


def _tipping(t: np.ndarray) -> np.ndarray:
    return (t > 1.5) & (t < 10.5)


def _frames(tag_scale: float, seed: int = 0):
    """A push to 6 deg and its retract on the estimator's 500 Hz grid, the tag at 30 Hz
    reading tag_scale x the contact kinematics' tilt with 0.02 deg of noise. The force falls
    as the object tips, and friction lowers it on the retract: that tells the compliance
    from the scale."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 12.0, 6001)
    ramp = np.clip((t - 1.0) / 5.0, 0.0, 1.0) - np.clip((t - 6.0) / 5.0, 0.0, 1.0)
    theta = np.deg2rad(6.0) * ramp
    friction = np.where(t > 6.0, 0.8, 0.0)
    n = np.where((t > 0.5) & (t < 11.5), 2.0 - 10.0 * theta - friction, 0.0)  # N
    phi = theta - np.arcsin((STANDOFF - COMPLIANCE * n) / RHO)
    x, z = RHO * np.sin(phi), RHO * np.cos(phi)
    t_frames = t[::17]
    tag = tag_scale * np.interp(t_frames, t, theta)
    tag = tag + rng.normal(0.0, np.deg2rad(0.02), t_frames.size)
    rest = t_frames < 0.4
    tipping = _tipping(t_frames)
    fallback = np.interp(t, t_frames, tag)
    return t_frames, tag, rest, tipping, t, x, z, n, fallback, theta


@pytest.mark.parametrize("tag_scale", [0.98, 1.0])
def test_a_tag_reading_low_is_a_camera_off_the_pivot_axis(tag_scale):
    *args, theta = _frames(tag_scale)
    est = refine_tilt(*args)
    assert est.source == "kinematic", est.note
    assert est.scale == pytest.approx(tag_scale, abs=2e-3)
    tipping = _tipping(args[4])
    assert np.abs(est.theta - theta)[tipping].max() < np.deg2rad(0.02)


def test_a_tag_reading_high_holds_the_scale_at_one_and_bends_the_kinematics_to_it():
    """A projection cannot read more tilt than there is, so a tag 1.5 % above the
    kinematics is evidence against their constants, not a scale: the kinematic tilt's slope
    moves towards the tag's (as far as the standoff and the compliance can take it), where a
    free scale of 1.015 left it at the kinematics' own 0.999."""
    *args, theta = _frames(1.015)
    est = refine_tilt(*args)
    assert est.source == "kinematic", est.note
    assert est.scale == pytest.approx(1.0, abs=1e-6)
    tipping = _tipping(args[4])
    slope = np.polyfit(theta[tipping], est.theta[tipping], 1)[0]
    assert slope > 1.003
