"""The offline estimator on synthetic trials with the DESIGN.md noise model."""

import copy
import dataclasses

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from tipdrake.estimation.estimate import EstimatorSettings, estimate
from tipdrake.estimation.fit import FitData, fit_models
from tipdrake.mechanics import STANDARD_GRAVITY
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial, random_object

BOX = SyntheticObject(name="box")  # the paper's box (objects.md truth)


def _random_trials(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for i in range(n):
        obj = random_object(rng)
        cfg = SyntheticConfig(eta=float(rng.uniform(0.1, 0.5)))
        cfg.wrench.force_sd = float(rng.uniform(0.02, 0.045))
        cfg.tilt.sd_deg = float(rng.uniform(0.1, 0.4))
        yield obj, make_trial(obj, cfg, seed=1000 + i)


@pytest.fixture(scope="module")
def random_results():
    return [(obj, estimate(trial)) for obj, trial in _random_trials(40, seed=2026)]


@pytest.mark.slow
def test_accuracy_and_coverage_over_random_objects(random_results):
    refused = [e.reason for _, e in random_results if not e.ok]
    assert not refused, refused
    err_m = np.array([abs(e.rel_error()["mass"]) for _, e in random_results])
    err_z = np.array([abs(e.rel_error()["z_c"]) for _, e in random_results])
    assert np.median(err_m) <= 0.01 and np.median(err_z) <= 0.01
    assert np.quantile(err_m, 0.95) <= 0.03 and np.quantile(err_z, 0.95) <= 0.03
    cover_m = np.mean(
        [e.combined.mass_ci95[0] <= o.mass <= e.combined.mass_ci95[1] for o, e in random_results]
    )
    cover_z = np.mean(
        [e.combined.z_c_ci95[0] <= o.z_c <= e.combined.z_c_ci95[1] for o, e in random_results]
    )
    cover_t = np.mean(
        [
            e.combined.theta_star_ci95[0] <= o.theta_star <= e.combined.theta_star_ci95[1]
            for o, e in random_results
        ]
    )
    assert cover_m >= 0.9 and cover_z >= 0.9 and cover_t >= 0.9


@pytest.mark.slow
def test_push_and_retract_biased_oppositely_combined_beats_both():
    for seed in range(3):
        e = estimate(make_trial(BOX, SyntheticConfig(eta=0.1), seed=seed))
        push = (e.push.mass - BOX.mass) / BOX.mass
        retract = (e.retract.mass - BOX.mass) / BOX.mass
        combined = abs(e.rel_error()["mass"])
        assert push < 0 < retract  # friction biases the phases in opposite directions
        assert combined < min(abs(push), abs(retract))
        # The joint fit recovers the friction lever: the ball radius of the fingertip.
        assert e.combined.friction_arm == pytest.approx(BOX.ball_radius, abs=0.004)


def test_box_matches_the_paper_and_more():
    e = estimate(make_trial(BOX, SyntheticConfig(eta=0.1), seed=11))
    rel = e.rel_error()
    assert e.ok and abs(rel["mass"]) < 0.01 and abs(rel["z_c"]) < 0.01
    assert abs(rel["theta_star"]) < 0.01
    assert e.series["tilt_source"] == "kinematic"
    out = e.to_json()
    assert set(out) >= {
        "status",
        "push",
        "retract",
        "combined",
        "truth",
        "rel_error",
        "f_max",
        "f_safe",
        "eta",
        "fit_ms",
        "max_theta",
    }
    assert (
        out["combined"]["mass_ci95"][0] < out["combined"]["mass"] < out["combined"]["mass_ci95"][1]
    )


def test_nothing_assumes_world_axes():
    cfg = SyntheticConfig(eta=0.2, push_yaw=2.3, pivot_point=(0.1, 0.55, 0.02), com_lateral=0.03)
    e = estimate(make_trial(BOX, cfg, seed=4))
    assert e.ok
    assert abs(e.rel_error()["mass"]) < 0.01 and abs(e.rel_error()["z_c"]) < 0.01


@pytest.mark.slow
def test_lighter_objects_get_wider_intervals_not_wrong_answers():
    """Over ten seeds each, the 95 % intervals of a light and a heavy box cover the truth
    (at least 8 of 10: a single seed misses 1 in 20 by design), and the light box's are
    more than twice as wide."""
    widths = {}
    for mass in (0.15, 3.0):
        obj = dataclasses.replace(BOX, mass=mass)
        covered, width = 0, []
        for seed in range(10):
            e = estimate(make_trial(obj, SyntheticConfig(eta=0.3), seed=seed))
            lo, hi = e.combined.mass_ci95
            covered += lo <= mass <= hi
            width.append((hi - lo) / mass)
        assert covered >= 8, (mass, covered)
        widths[mass] = float(np.median(width))
    assert widths[0.15] > 2 * widths[3.0]


def test_quaternion_logs_with_flips_and_drops_estimate_the_same():
    cfg = SyntheticConfig(eta=0.2, log_quaternion=True)
    cfg.tilt.flip_prob, cfg.tilt.drop_prob = 0.1, 0.05
    e = estimate(make_trial(BOX, cfg, seed=6))
    assert e.ok and abs(e.rel_error()["mass"]) < 0.01 and abs(e.rel_error()["z_c"]) < 0.01


# --- refusals -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def nominal():
    return make_trial(BOX, SyntheticConfig(eta=0.3, speed=0.01), seed=8)


def test_no_tipping_is_refused(nominal):
    """A push into something that never tips: force rises and plateaus, no tilt."""
    trial = copy.deepcopy(nominal)
    in_contact = np.linalg.norm(trial.force, axis=1) > 0.3
    peak = np.argmax(np.linalg.norm(trial.force, axis=1))
    trial.force[in_contact & (np.arange(len(trial)) > peak)] = trial.force[peak]
    trial.theta[:] = trial.theta[0]
    e = estimate(trial)
    assert not e.ok and "no tipping" in e.reason


def test_tilt_too_small_is_refused(nominal):
    trial = copy.deepcopy(nominal)
    trial.theta = trial.theta * 0.005
    trial.p = np.tile(trial.p[0], (len(trial), 1))  # the finger's path no longer says tilt
    e = estimate(trial)
    assert not e.ok and ("tilt range too small" in e.reason or "no push-retract" in e.reason)


def test_sliding_is_refused(nominal):
    """The object slides: the finger travels far more than the tilt explains."""
    trial = copy.deepcopy(nominal)
    trial.theta = trial.theta * 0.3
    e = estimate(trial)
    assert not e.ok and "sliding detected" in e.reason


def test_non_monotonic_force_is_refused(nominal):
    trial = copy.deepcopy(nominal)
    mag = np.linalg.norm(trial.force, axis=1)
    wobble = 0.5 * mag.max() * np.sin(2 * np.pi * trial.t / 3.0)
    trial.force[mag > 0.1] += np.outer(wobble[mag > 0.1], [1.0, 0, 0])
    e = estimate(trial)
    assert not e.ok and "monotonically" in e.reason


def test_no_retract_is_refused(nominal):
    trial = copy.deepcopy(nominal)
    stop = int(np.flatnonzero(trial.phase == "retract")[0]) + 10
    for name in ("t", "force", "p", "theta", "phase"):
        setattr(trial, name, getattr(trial, name)[:stop])
    e = estimate(trial)
    assert not e.ok and e.reason


def test_logged_tilt_age_removes_the_camera_latency_from_the_estimate():
    """Frames dated at capture (t - tilt_age): a 150 ms camera gives the 30 ms camera's
    estimate; without the column the latency is calibrated from the data and dates them."""

    def fit(latency_s: float, log_age: bool):
        cfg = SyntheticConfig(
            speed=0.01, tilt=TiltNoiseConfig(latency_s=latency_s), log_tilt_age=log_age
        )
        return estimate(make_trial(SyntheticObject(), cfg, seed=2))

    fast, slow = fit(0.03, True), fit(0.15, True)
    assert slow.combined.mass == pytest.approx(fast.combined.mass, rel=5e-4)
    assert slow.combined.z_c == pytest.approx(fast.combined.z_c, rel=5e-4)
    assert slow.tilt_latency_s == pytest.approx(0.15, abs=0.002)  # as logged, to a sample
    undated = fit(0.15, False)
    assert undated.tilt_latency_s == pytest.approx(0.15, abs=0.02)
    assert any(n.startswith("tag latency not logged: calibrated at") for n in undated.notes)
    assert undated.to_json()["tilt_latency_s"] == undated.tilt_latency_s
    assert undated.combined.mass == pytest.approx(fast.combined.mass, rel=5e-4)
    assert undated.combined.z_c == pytest.approx(fast.combined.z_c, rel=5e-4)


def test_an_ideal_tag_that_repeats_its_rest_reading_still_pins_the_tilt_zero():
    """With every sensor error off, the tag reads exactly 0 at rest: one value, repeated,
    so the frames found by a change of value are one at rest. Counted by the camera's rate
    instead, the rest keeps the tilt's zero pinned (m -0.9 %, z_c +0.8 % without)."""
    cfg = SyntheticConfig(
        wrench=WrenchNoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        tilt=TiltNoiseConfig(sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0, flip_prob=0.0),
    )
    err = estimate(make_trial(BOX, cfg, seed=0)).rel_error()
    assert abs(err["mass"]) < 0.003
    assert abs(err["z_c"]) < 0.003


@pytest.mark.slow
def test_tool_inertia_out_of_contact_stays_out_of_the_force_baseline():
    """Out of contact the F/T still reads the tool's inertia (m_tool a) while the arm moves.
    A move after the retract must not enter the bias/drift baseline: those samples are left
    out by the fingertip's acceleration. Without that, this one-signed 16 mN pulse shifted
    the mass by +0.11 % on every seed (leaving samples out costs a few 0.01 % of scatter)."""
    shifts = []
    for seed in range(6):
        trial = make_trial(BOX, SyntheticConfig(eta=0.5, hold_s=2.0), seed=seed)
        t, u = trial.t, trial.meta.geometry().push_direction
        phase = (t - (t[-1] - 1.5)) / 0.5
        a = np.where((phase > 0) & (phase < 1), 0.05 * np.sin(np.pi * np.clip(phase, 0, 1)), 0)
        travel = cumulative_trapezoid(cumulative_trapezoid(a, t, initial=0.0), t, initial=0.0)
        moved = copy.deepcopy(trial)
        moved.p = trial.p - np.outer(travel, u)  # the finger moves off, away from the object
        moved.force = trial.force - np.outer(0.32 * a, u)  # what a 0.32 kg tool adds
        shifts.append(estimate(moved).combined.mass / estimate(trial).combined.mass - 1)
    assert abs(np.mean(shifts)) < 4e-4


def test_tilts_before_the_base_lifts_clear_are_left_out_of_the_fit():
    """The push is fitted from where the tilt first reaches min_fit_tilt, the retract until
    it last leaves it (by time, so a noisy tilt does not pick its own positive noise)."""
    trial = make_trial(BOX, SyntheticConfig(eta=0.5), seed=3)
    e = estimate(trial)
    theta, cut = e.series["theta"], EstimatorSettings().min_fit_tilt
    (p0, p1), (r0, r1) = e.series["push"], e.series["retract"]
    (f0, f1), (g0, g1) = e.series["push_fit"], e.series["retract_fit"]
    assert p0 < f0 and f1 == p1 and g0 == r0 and g1 < r1
    assert theta[f0] >= cut and np.all(theta[p0:f0] < cut)
    assert theta[g1 - 1] >= cut and np.all(theta[g1:r1] < cut)
    everything = estimate(trial, EstimatorSettings(min_fit_tilt=0.0))
    assert everything.series["push_fit"] == (p0, p1)
    assert everything.series["retract_fit"] == (r0, r1)


def _speed_changing_fit(seed: int, inertia_ratio: float | None):
    """The combined fit of a push that speeds up at the start and brakes at the end (as
    the MPC does), then retraces it, with torque noise; the tool's inertia already removed."""
    rng = np.random.default_rng(seed)
    m, z_c, d, lever, ratio = BOX.mass, BOX.z_c, BOX.d, BOX.ball_radius, 1.0 / 3.0
    t = np.linspace(0.0, 4.0, 200)
    theta_ddot = 0.2 * (np.exp(-(((t - 0.5) / 0.5) ** 2)) - np.exp(-(((t - 3.5) / 0.5) ** 2)))
    step = t[1] - t[0]
    theta = 0.017 + np.cumsum(0.005 + np.cumsum(theta_ddot) * step) * step
    theta, theta_ddot = np.r_[theta, theta[::-1]], np.r_[theta_ddot, theta_ddot[::-1]]
    inertia = (1.0 + ratio) * m * (d**2 + z_c**2)
    clean = m * STANDARD_GRAVITY * (d * np.cos(theta) - z_c * np.sin(theta))
    clean = clean + inertia * theta_ddot
    f_t = np.r_[-np.ones(200), np.ones(200)] * 0.4 * clean / BOX.push_height
    tau = clean + lever * f_t + rng.normal(0.0, 1e-3, len(theta))
    data = FitData(theta, tau, f_t, [], theta_ddot, inertia_ratio)
    push, retract = np.arange(200), np.arange(200, 400)
    return fit_models(
        [(data.subset(push), False), (data.subset(retract), False), (data, True)],
        d,
        STANDARD_GRAVITY,
    )[2]


def test_inertia_tied_to_mass_and_com_halves_the_scatter_a_free_one_adds():
    """Where the speed changes, a free I trades off against the mass under noise; a rigid
    body's I = (1 + ratio) m (d^2 + z_c^2) does not, and both stay unbiased."""
    spread = {}
    for ratio in (None, 1.0 / 3.0):
        fits = [_speed_changing_fit(seed, ratio) for seed in range(20)]
        mass = np.array([f.mass for f in fits]) / BOX.mass - 1.0
        z_c = np.array([f.z_c for f in fits]) / BOX.z_c - 1.0
        assert abs(mass.mean()) < 2e-4 and abs(z_c.mean()) < 2e-4
        spread[ratio] = mass.std()
    assert spread[1.0 / 3.0] < 0.6 * spread[None]
    tied = _speed_changing_fit(0, 1.0 / 3.0)
    assert tied.inertia == pytest.approx((4.0 / 3.0) * BOX.mass * (BOX.d**2 + BOX.z_c**2), rel=0.01)
