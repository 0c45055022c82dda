"""Probe sets (tipdrake-probe/1): mass and the 3-D CoM jointly from pushes on several faces,
with no planar-CoM prior."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from tipdrake.errors import TrialFormatError
from tipdrake.estimation.probe_fit import estimate_probe
from tipdrake.probe import Probe, Width, read_probe, write_probe
from tipdrake.synthetic import (
    SyntheticBlock,
    probe_trials,
    random_real_rig_probe,
)

BLOCK = SyntheticBlock()
TRUTH = {"mass": BLOCK.mass, "com": np.array(BLOCK.com)}
MEASURED = (Width(0, 1, BLOCK.size_y, 0.0003),)  # the -y / +y pair, by ruler


def _probe(faces=("-y", "+y", "-x"), widths=MEASURED, seed=0):
    trials = probe_trials(BLOCK, faces, seed=seed)
    return Probe([f"trial_{k}.csv" for k in range(len(trials))], trials, list(widths), "b", TRUTH)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """One probe set on disk (three synthetic trials are a few seconds to make)."""
    path = tmp_path_factory.mktemp("probe") / "PROBE.json"
    return write_probe(probe_trials(BLOCK, seed=5), path, list(MEASURED), "block", TRUTH)


def _inside(lo_hi, value) -> bool:
    return lo_hi[0] <= value <= lo_hi[1]


@pytest.mark.parametrize(
    "seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)]
)
def test_three_faces_give_mass_and_the_full_com(seed):
    e = estimate_probe(_probe(seed=seed))
    assert e.ok, e.reason
    errors = e.errors()
    assert abs(errors["mass"]) < 0.01
    assert max(abs(c) for c in errors["com"]) < 0.001
    assert _inside(e.mass_ci95, BLOCK.mass)
    assert all(_inside(ci, t) for ci, t in zip(e.com_ci95, BLOCK.com, strict=True))
    assert e.warnings == [] and len(e.trials) == 3
    assert all(t["theta_star"] > 0 for t in e.trials)


@pytest.mark.slow
def test_real_rig_probe_sets_are_covered():
    """A real rig's tag and lift-off, widths known to 0.3 mm: 95 % intervals cover m and
    every CoM coordinate in at least 90 % of 20 random blocks."""
    rng = np.random.default_rng(4)
    covered = []
    for s in range(20):
        probe = random_real_rig_probe(rng, seed=100 * s)
        e = estimate_probe(probe)
        assert e.ok, e.reason
        truth = probe.truth
        covered.append(
            [_inside(e.mass_ci95, truth["mass"])]
            + [_inside(ci, t) for ci, t in zip(e.com_ci95, truth["com"], strict=True)]
        )
    assert np.all(np.mean(covered, axis=0) >= 0.9), np.mean(covered, axis=0)


@pytest.mark.slow
def test_two_opposite_faces_give_mass_one_planar_coordinate_and_z():
    e = estimate_probe(_probe(faces=("-y", "+y")))
    assert e.ok and e.com[0] is None and e.com_ci95[0] is None
    assert abs(e.errors()["mass"]) < 0.01 and abs(e.com[1] - BLOCK.com[1]) < 0.001
    assert any("not observed" in n for n in e.notes)


@pytest.mark.slow
def test_pushes_in_one_direction_cannot_fix_the_mass():
    e = estimate_probe(_probe(faces=("-y", "-x"), widths=()))
    assert not e.ok and "do not fix the mass" in e.reason


@pytest.mark.slow
def test_a_width_between_edges_that_are_not_opposite_is_refused():
    e = estimate_probe(_probe(widths=(Width(0, 2, 0.1, 0.0),)))
    assert not e.ok and "do not tip about opposite parallel edges" in e.reason


@pytest.mark.slow
def test_a_wrong_width_moves_the_estimate_and_its_sd_widens_it():
    good = estimate_probe(_probe())
    off = estimate_probe(_probe(widths=(Width(0, 1, BLOCK.size_y + 0.003, 0.0),)))
    assert abs(off.mass - BLOCK.mass) > 5 * abs(good.mass - BLOCK.mass)
    unsure = estimate_probe(_probe(widths=(Width(0, 1, BLOCK.size_y, 0.003),)))
    width = lambda ci: ci[1] - ci[0]  # noqa: E731
    assert width(unsure.mass_ci95) > 3 * width(good.mass_ci95)


@pytest.mark.slow
def test_cli_estimates_a_probe_file(tmp_path, written):
    path = written
    assert len(read_probe(path).trials) == 3
    cli = [sys.executable, "-m", "tipdrake.cli", "estimate", str(path)]
    table = subprocess.run(
        [*cli, "--plot", str(tmp_path / "p.png")], capture_output=True, text=True
    )
    assert table.returncode == 0, table.stderr
    assert "com y" in table.stdout and (tmp_path / "p.png").stat().st_size > 0
    out = json.loads(subprocess.run([*cli, "--json"], capture_output=True, text=True).stdout)
    assert out["status"] == "ok" and len(out["com"]) == 3 and out["warnings"] == []
    assert abs(out["errors"]["mass"]) < 0.01


@pytest.mark.parametrize(
    "edit,message",
    [
        (lambda d: d.update(trials=["trial_0.csv"]), "at least two trial CSV paths"),
        (lambda d: d["widths"][0].update(width=-0.1), "'width' must be positive"),
        (lambda d: d["widths"][0].update(trials=[0, 7]), "must be two different indexes"),
        (lambda d: d.update(truth={"mass": 1.0}), "'truth' must have"),
    ],
)
def test_bad_probe_files_are_bad_input(tmp_path, written, edit, message):
    shutil.copytree(written.parent, tmp_path / "set")
    path = tmp_path / "set" / "PROBE.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    with pytest.raises(TrialFormatError, match=message):
        read_probe(path)
    run = subprocess.run(
        [sys.executable, "-m", "tipdrake.cli", "estimate", str(path)],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and run.stderr.count("\n") == 1
