"""Segmentation: contact spans the whole push-retract even where the force sinks under the
noise floor while the fingertip still presses the leaning object."""

from __future__ import annotations

import numpy as np

from tipdrake.estimation.segmentation import segment

RATE = 500.0
TOUCH, TOP = 0.01, 0.03  # m of fingertip travel at touch-down and at the reversal


def _trial(dip_s: float, seed: int = 0):
    """A push to TOP at 5 mm/s, `dip_s` of crawling at the top where the push force is
    below the noise floor (a light object near F_safe, pushed slowly), then the retract.
    The force is 1 N falling to 0 along the push, 0.5 N rising again along the retract."""
    rng = np.random.default_rng(seed)
    v = 0.005
    legs = [(1.0, 0.0, 0.0), ((TOP) / v, 0.0, v), (dip_s, TOP, 0.0), (TOP / v, TOP, -v)]
    t_parts, s_parts = [], []
    t0 = 0.0
    for duration, s0, speed in legs:
        t = t0 + np.arange(0.0, duration, 1.0 / RATE)
        t_parts.append(t)
        s_parts.append(s0 + speed * (t - t0))
        t0 += duration
    t_parts.append(t0 + np.arange(0.0, 1.0, 1.0 / RATE))
    s_parts.append(np.zeros(len(t_parts[-1])))
    t, s = np.concatenate(t_parts), np.concatenate(s_parts)
    reversal = len(np.concatenate(t_parts[:3]))
    pushing = (s > TOUCH) & (np.arange(len(t)) < reversal)
    retracting = (s > TOUCH) & (np.arange(len(t)) >= reversal)
    force_x = np.zeros(len(t))
    force_x[pushing] = 1.0 - (s[pushing] - TOUCH) / (TOP - TOUCH)
    force_x[retracting] = 0.5 * (TOP - s[retracting]) / (TOP - TOUCH) + 0.05
    dwell = np.arange(len(t)) >= len(np.concatenate(t_parts[:2]))
    force_x[dwell & (np.arange(len(t)) < reversal)] = 0.0
    force = np.zeros((len(t), 3))
    force[:, 0] = force_x
    force += 0.005 * rng.standard_normal(force.shape)
    p = np.zeros((len(t), 3))
    p[:, 0] = s
    return t, force, p, reversal


def test_a_long_dip_under_the_noise_floor_at_the_top_is_still_contact():
    for dip_s in (0.5, 3.0):  # within and beyond the 1 s bridge of force gaps
        t, force, p, reversal = _trial(dip_s)
        seg = segment(t, force, p, np.array([1.0, 0.0, 0.0]))
        c0, c1 = seg.contact
        s = p[:, 0]
        assert abs(s[c0] - TOUCH) < 0.002 and abs(s[c1 - 1] - TOUCH) < 0.004
        # The reversal is where the finger is furthest along: in the crawl at the top.
        assert seg.push[1] == seg.retract[0] == seg.reversal
        assert reversal - dip_s * RATE - 0.1 * RATE <= seg.reversal <= reversal


def test_a_force_blip_while_the_finger_is_behind_the_touch_point_is_not_contact():
    """Only gaps spent ahead of the touch point join runs: a spike during the approach,
    more than the bridge before touch-down, stays apart."""
    t, force, p, _ = _trial(0.5)
    blip = (t > 0.2) & (t < 0.4)  # the finger is still at the start, 2 s before it touches
    force[blip, 0] += 0.05
    seg = segment(t, force, p, np.array([1.0, 0.0, 0.0]))
    assert abs(p[seg.contact[0], 0] - TOUCH) < 0.002


def test_a_force_spike_during_the_approach_is_not_contact():
    """A 0.5 N, 0.2 s spike (a cable bump) while the finger approaches, 0.5 s before it
    touches (within the 1 s bridge) or 1.5 s before (beyond it, while the finger moves
    ahead of the spike): the finger comes from behind, so the spike does not start the
    contact, and the baseline comes from the samples before the real touch-down."""
    for lead_s in (0.5, 1.5):
        t, force, p, _ = _trial(0.5)
        s = p[:, 0]
        t_touch = t[np.argmax(s > TOUCH)]
        spike = (t > t_touch - lead_s - 0.2) & (t < t_touch - lead_s)
        force[spike, 0] += 0.5
        seg = segment(t, force, p, np.array([1.0, 0.0, 0.0]))
        assert abs(s[seg.contact[0]] - TOUCH) < 0.002, lead_s
