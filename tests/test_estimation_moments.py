"""Without com_xy the estimate still runs: theta* and the two moments one push fixes, m d and
m z_c, with intervals; mass and z_c are null, with a note saying why."""

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from tipdrake.estimation.estimate import estimate
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial, random_object
from tipdrake.trial import read_trial, write_trial


@pytest.fixture(scope="module")
def box():
    trial = make_trial(SyntheticObject(), SyntheticConfig(eta=0.3), seed=2)
    blind = copy.deepcopy(trial)
    blind.meta.com_xy = None
    return trial, estimate(trial), estimate(blind)


def test_moments_without_com_xy_are_those_of_the_full_estimate(box):
    _, full, blind = box
    assert blind.ok and blind.moments_only
    for key in ("m_d", "m_z_c"):
        assert blind.moments()[key] == pytest.approx(full.moments()[key], rel=1e-9)
    assert blind.combined.theta_star == pytest.approx(full.combined.theta_star, rel=1e-9)
    assert any(n.startswith("no com_xy: one push fixes only m d and m z_c") for n in blind.notes)


def test_the_json_gives_null_mass_and_z_c_and_the_moments(box):
    _, _, blind = box
    out = blind.to_json()
    for name in ("push", "retract", "combined"):
        assert out[name]["mass"] is None and out[name]["z_c"] is None
        assert out[name]["theta_star"] > 0
    assert out["combined"]["mass_ci95"] is None
    lo, hi = out["moments"]["m_d_ci95"]
    assert lo < out["moments"]["m_d"] < hi
    assert "rel_error" not in out and "theta_star" not in out["truth"]


@pytest.mark.slow
def test_moment_intervals_cover_the_truth():
    rng = np.random.default_rng(11)
    inside = []
    for i in range(30):
        obj = random_object(rng)
        trial = make_trial(obj, SyntheticConfig(eta=float(rng.uniform(0.1, 0.7))), seed=i)
        trial.meta.com_xy = None
        e = estimate(trial)
        m = e.moments()
        truth = (obj.mass * obj.d, obj.mass * obj.z_c)
        inside.append(m["m_d_ci95"][0] <= truth[0] <= m["m_d_ci95"][1])
        inside.append(m["m_z_c_ci95"][0] <= truth[1] <= m["m_z_c_ci95"][1])
    assert np.mean(inside) >= 0.9


def test_a_com_prior_sd_widens_mass_but_not_the_moments(box):
    trial, full, _ = box
    unsure = copy.deepcopy(trial)
    unsure.meta.com_xy_sd = 0.003
    e = estimate(unsure)
    width = lambda ci: ci[1] - ci[0]  # noqa: E731
    assert width(e.combined.mass_ci95) > 3 * width(full.combined.mass_ci95)
    for key in ("m_d_ci95", "m_z_c_ci95"):
        assert width(e.moments()[key]) == pytest.approx(width(full.moments()[key]), rel=1e-6)


@pytest.mark.slow
def test_cli_estimates_a_log_without_com_xy(tmp_path, box):
    trial, _, _ = box
    csv_path, json_path = write_trial(trial, tmp_path / "t")
    sidecar = json.loads(json_path.read_text())
    del sidecar["com_xy"]
    json_path.write_text(json.dumps(sidecar))
    assert read_trial(csv_path).meta.com_xy is None
    cli = [sys.executable, "-m", "tipdrake.cli", "estimate", str(csv_path)]
    table = subprocess.run(cli, capture_output=True, text=True)
    assert table.returncode == 0, table.stderr
    assert "m d (kg m)" in table.stdout and "no com_xy" in table.stdout
    out = json.loads(subprocess.run([*cli, "--json"], capture_output=True, text=True).stdout)
    assert out["status"] == "ok" and out["combined"]["mass"] is None
    assert out["moments"]["m_z_c"] > 0
