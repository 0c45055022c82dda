"""Priors with uncertainty: com_xy_sd and pivot_sd in the sidecar widen every interval as
far as those priors move the estimate, so a prior that is off by its SD is still covered."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tipdrake.errors import TrialFormatError
from tipdrake.estimation.estimate import estimate
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial, random_object
from tipdrake.trial import read_trial, write_trial

COM_SD, PIVOT_SD = 0.002, 0.003  # m: a ruler's and a table edge's millimetres


def _campaign(declare: bool, n: int = 30):
    """Random objects whose declared com_xy and pivot are drawn off by their SDs."""
    rng = np.random.default_rng(5)
    out = []
    for i in range(n):
        obj = random_object(rng)
        trial = make_trial(obj, SyntheticConfig(eta=float(rng.uniform(0.1, 0.7))), seed=500 + i)
        meta = trial.meta
        d_true = meta.geometry().d
        meta.com_xy = meta.com_xy + rng.normal(0.0, COM_SD, 2)
        meta.pivot_point = meta.pivot_point + rng.normal(0.0, PIVOT_SD, 3)
        if declare:
            meta.com_xy_sd, meta.pivot_sd = COM_SD, PIVOT_SD
        out.append((estimate(trial), d_true))
    return out


def _coverage(results, name: str) -> float:
    inside = []
    for e, _ in results:
        lo, hi = getattr(e.combined, f"{name}_ci95")
        inside.append(lo <= e.truth[name] <= hi)
    return float(np.mean(inside))


@pytest.fixture(scope="module")
def declared():
    return _campaign(declare=True)


@pytest.mark.slow
def test_priors_off_by_their_sd_are_covered_when_declared(declared):
    assert all(e.ok for e, _ in declared)
    for name in ("mass", "z_c", "theta_star"):
        assert _coverage(declared, name) >= 0.9, name


@pytest.mark.slow
def test_the_same_priors_undeclared_give_confidently_wrong_intervals():
    undeclared = _campaign(declare=False, n=10)
    assert _coverage(undeclared, "mass") < 0.5 and _coverage(undeclared, "z_c") < 0.5


@pytest.mark.slow
def test_intervals_are_no_wider_than_the_priors_imply(declared):
    """With one push the data fix m d, so the mass's relative SD is at least sd(d) / d: the
    median interval stays within 1.5x of what the declared priors alone imply."""
    ratios = []
    for e, d in declared:
        c = e.combined
        rel_sd = (c.mass_ci95[1] - c.mass_ci95[0]) / (2 * 1.959964 * c.mass)
        implied = np.hypot(COM_SD, PIVOT_SD) / d
        ratios.append(rel_sd / implied)
    assert 0.5 < np.median(ratios) <= 1.5


def test_prior_sds_round_trip(tmp_path):
    trial = make_trial(SyntheticObject(), SyntheticConfig(), seed=0)
    trial.meta.com_xy_sd, trial.meta.pivot_sd = 0.001, 0.002
    write_trial(trial, tmp_path / "t")
    back = read_trial(tmp_path / "t.csv")
    assert (back.meta.com_xy_sd, back.meta.pivot_sd) == (0.001, 0.002)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """One clean trial on disk, copied by the tests that edit it."""
    trial = make_trial(SyntheticObject(), SyntheticConfig(), seed=0)
    return write_trial(trial, tmp_path_factory.mktemp("trial") / "t")


@pytest.mark.parametrize("value", [-0.001, "2 mm", True])
def test_a_bad_prior_sd_is_bad_input(tmp_path, written, value):
    csv_path, json_path = (Path(shutil.copy(p, tmp_path)) for p in written)
    sidecar = json.loads(json_path.read_text())
    sidecar["com_xy_sd"] = value
    json_path.write_text(json.dumps(sidecar))
    with pytest.raises(TrialFormatError, match="'com_xy_sd' must be a non-negative number"):
        read_trial(csv_path)
    run = subprocess.run(
        [sys.executable, "-m", "tipdrake.cli", "estimate", str(csv_path)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0 and "com_xy_sd" in run.stderr
