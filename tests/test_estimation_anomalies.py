"""Sensor anomalies: an F/T spike and a gap in the tag's frames each raise their warning,
leave the estimate where it was, and clean logs (the clean model and a real rig's tag
tracker, with its dropped frames) raise neither."""

import dataclasses

import numpy as np
import pytest

from tipdrake.estimation.anomalies import TILT_GAP_S, force_spikes, sensor_anomalies, tilt_gap
from tipdrake.estimation.estimate import estimate
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial, real_rig_config

BOX = SyntheticObject()


def _contact(trial):
    touching = np.linalg.norm(trial.force, axis=1) > 0.5
    idx = np.flatnonzero(touching)
    return trial.t[idx[0]], trial.t[idx[-1]]


@pytest.mark.slow
def test_clean_logs_raise_no_anomaly():
    rng = np.random.default_rng(0)
    for seed in range(12):
        cfg = SyntheticConfig(eta=0.3) if seed % 2 else real_rig_config(rng)
        trial = make_trial(BOX, cfg, seed=seed)
        assert sensor_anomalies(trial, *_contact(trial)) == [], seed


def test_a_force_spike_is_reported_and_dropped_by_the_fit():
    trial = make_trial(BOX, SyntheticConfig(eta=0.3), seed=3)
    clean = estimate(trial)
    t0, t1 = _contact(trial)
    i = int(np.searchsorted(trial.t, 0.5 * (t0 + t1)))
    force = trial.force.copy()
    force[i : i + 3] += [6.0, 0.0, 0.0]  # 6 N for 6 ms
    spiked = estimate(dataclasses.replace(trial, force=force))
    assert spiked.ok
    codes = [w.code for w in spiked.warnings]
    assert codes == ["force_spikes"], codes
    assert spiked.warnings[0].message.startswith("1 F/T spike of up to 6.0 N")
    for k in ("mass", "z_c"):
        got, ref = getattr(spiked.combined, k), getattr(clean.combined, k)
        assert abs(got / ref - 1.0) < 0.002, (k, got, ref)
    assert force_spikes(trial.force) is None
    stepped = trial.force.copy()
    stepped[i:] -= [2.0, 0.0, 0.0]  # a contact let go at once is a step, not a spike
    assert force_spikes(stepped) is None


def _tag_lost(trial, t_from: float, seconds: float, age: bool):
    lost = (trial.t >= t_from) & (trial.t < t_from + seconds)
    visible = trial.fresh & ~lost
    out = dataclasses.replace(trial, tag_visible=visible)
    if age:
        grown = trial.tilt_age.copy()
        grown[lost] = trial.tilt_age[lost] + (trial.t[lost] - t_from)
        out = dataclasses.replace(out, tilt_age=grown)
    return out


def test_a_tag_gap_in_contact_is_reported_with_or_without_a_logged_age():
    for age in (False, True):
        trial = make_trial(BOX, SyntheticConfig(eta=0.3, log_tilt_age=age), seed=4)
        t0, t1 = _contact(trial)
        mid = 0.5 * (t0 + t1)
        short = _tag_lost(trial, mid, 0.5 * TILT_GAP_S, age)
        assert tilt_gap(short, t0, t1) is None
        gapped = _tag_lost(trial, mid, 0.6, age)
        warning = tilt_gap(gapped, t0, t1)
        assert warning is not None and warning.code == "tilt_gap"
        assert "0.6" in warning.message, warning.message
        e = estimate(gapped)
        assert e.ok and "tilt_gap" in [w.code for w in e.warnings]
        # out of contact, the same gap is the tag's business alone
        assert tilt_gap(_tag_lost(trial, t1 + 0.1, 0.6, age), t0, t1) is None
