"""The MPC's cycle budget: how long its retract can afford to dwell at the top of the tilt (pure).

The MPC has to finish its cycle in at most half the time of the paper's constant-speed
push; on the short tilt ranges (eta 0.65) it has about half the samples, and the ends of
the range carry the information. So where its push has reversed, it sets a deadline,
`SpeedLimits.cycle_budget` of the constant speed's cycle predicted from that reversal
point, and the finger dwells, holding still (the object rests on it at the top tilt), for
at most `SpeedLimits.top_dwell_s`, as long as the rest of the retract, at its default
speeds, still ends by the deadline. The retract's other end is slow already.

Why from the reversal point and not from the trigger: both controllers stop at the same
tilt, while the MPC meets its trigger faster and so further from its stop; predicted with
the constant speed's own braking, reversal and stop at a_max, the budget matches the
constant speed's measured cycle (benchmarks/bench_closed_loop.py prints both).

Why a dwell: it puts its samples at the top tilt itself, where the slope information lies,
instead of spreading them below it as a slow band would, and it costs no braking and speeding
up. Why a cap of 2 s: the online estimator calls tipping early (from the tilt as well as the
force), so the push leaves its cautious speed early, and the short ranges, bound by the
budget, need that time at the top. CHANGELOG.md has the measurements behind both choices.

The dwell is decided once, on where the fingertip is when it reverses, so what the
prediction leaves out of the braking before it is paid for already. The prediction is
closed-form (trapezoidal speed profiles at the retract's speed caps and acceleration
bounds), a few microseconds, rather than a rollout of the push logic.
"""

from __future__ import annotations

import math

from tipdrake.control.mpc_speed import SpeedLimits


def travel_time(
    distance: float, v_start: float, v_cruise: float, accel: float, v_end: float | None = None
) -> float:
    """Time to cover `distance` (m) from speed v_start, changing speed at `accel` towards
    v_cruise and, if v_end is given, changing again in time to arrive at v_end (speeds
    are magnitudes, m/s). Without room to reach v_cruise, the profile is a triangle."""
    if distance <= 0.0:
        return 0.0
    end = v_cruise if v_end is None else v_end
    d_start = abs(v_cruise**2 - v_start**2) / (2.0 * accel)
    d_end = abs(v_cruise**2 - end**2) / (2.0 * accel)
    if d_start + d_end <= distance:
        ramps = (abs(v_cruise - v_start) + abs(v_cruise - end)) / accel
        return ramps + (distance - d_start - d_end) / v_cruise
    if v_end is None:  # speeding up all the way
        return (math.sqrt(v_start**2 + 2.0 * accel * distance) - v_start) / accel
    peak = math.sqrt(max(v_start**2, end**2, (2.0 * accel * distance + v_start**2 + end**2) / 2))
    return (2.0 * peak - v_start - end) / accel


def retract_time(
    limits: SpeedLimits, theta: float, s: float, s_free: float, dtheta_dx: float
) -> float:
    """Predicted duration (s) of the MPC's retract from rest at tilt theta (rad) and travel s
    (m), back to the start (s = 0). s_free: the travel behind which the fingertip is out of
    contact. The tilt follows theta - dtheta_dx (s - s_now), the contact kinematics at rest
    (no compliance)."""
    g = dtheta_dx
    v_cap = limits.speed_cap(g)
    v_slow = min(limits.v_cautious, v_cap)
    fast = max(theta - limits.settle_tilt, 0.0) / g
    low = max(min(theta, limits.settle_tilt) - limits.fit_tilt, 0.0) / g
    s_fit = s - max(theta - limits.fit_tilt, 0.0) / g
    exit_ = max(s_fit - s_free, 0.0)
    t = travel_time(fast, 0.0, v_cap, limits.a_max, v_end=v_slow)
    t += low / v_slow
    t += travel_time(exit_, v_slow, v_cap, limits.a_exit)
    v_out = min(v_cap, math.sqrt(v_slow**2 + 2.0 * limits.a_exit * exit_))
    return t + travel_time(min(s_free, s), v_out, limits.v_free, limits.a_free, v_end=0.0)


def constant_cycle(s_reverse: float, s_contact: float, speed: float, accel: float) -> float:
    """The paper's constant-speed cycle (s) for a push that reverses at travel s_reverse:
    from contact at s_contact, at `speed`, braking to the reversal, back up to `speed` and
    braking to a stop at the start, at `accel` (the push logic's ramps). Braking from the
    trigger s_t stops at s_reverse = s_t + v^2 / 2a; the profile takes (2 s_t - s_contact) / v
    + 2.5 v / a, which is (2 s_reverse - s_contact) / v + 1.5 v / a."""
    return (2.0 * s_reverse - s_contact) / speed + 1.5 * speed / accel


def deadline(
    limits: SpeedLimits, s_reverse: float, s_contact: float, t_contact: float, speed: float
) -> float:
    """Where the push reversed (travel s_reverse; contact at s_contact and t_contact): the
    time by which the MPC's cycle should end, cycle_budget of the constant-speed (`speed`)
    one's, whose ramps are at limits.a_max. -inf (no dwell at the top) when an input is
    unusable."""
    values = (s_reverse, s_contact, t_contact, speed)
    if not all(math.isfinite(x) for x in values) or speed <= 0.0:
        return -math.inf
    cycle = constant_cycle(s_reverse, s_contact, speed, limits.a_max)
    return t_contact + limits.cycle_budget * cycle


def top_dwell(
    limits: SpeedLimits,
    theta: float,
    s: float,
    s_free: float,
    dtheta_dx: float,
    time_left: float,
) -> float:
    """How long (s) the retract may dwell (hold still) where the push reversed (tilt theta,
    travel s) and still end within time_left (s) at its default speeds: at most
    limits.top_dwell_s, 0 when it cannot afford any or an input is unusable."""
    values = (theta, s, s_free, dtheta_dx)
    if not all(math.isfinite(x) for x in values) or dtheta_dx <= 0.0 or math.isnan(time_left):
        return 0.0
    rest = retract_time(limits, theta, s, s_free, dtheta_dx)
    return min(limits.top_dwell_s, max(0.0, time_left - rest))
