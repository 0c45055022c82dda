"""The tipdrake-trial/1 log: round trips, quaternion tilt, and every validation error."""

import copy
import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tipdrake.cli import main
from tipdrake.errors import TrialFormatError
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial
from tipdrake.trial import read_trial, stem_paths, write_trial


@pytest.fixture(scope="module")
def small_trial():
    """A short box trial (fast finger) with quaternions, drops and flips."""
    cfg = SyntheticConfig(eta=0.4, speed=0.02, log_quaternion=True, hold_s=0.5)
    cfg.tilt.drop_prob = 0.05
    cfg.tilt.flip_prob = 0.2
    return make_trial(SyntheticObject(name="box"), cfg, seed=3)


@pytest.fixture()
def log(tmp_path, small_trial):
    write_trial(small_trial, tmp_path / "trial")
    return tmp_path / "trial.csv"


def test_round_trip(log, small_trial):
    back = read_trial(log)
    np.testing.assert_allclose(back.t, small_trial.t, rtol=1e-8)
    np.testing.assert_allclose(back.force, small_trial.force, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(back.p, small_trial.p, rtol=1e-8)
    assert back.meta.truth == small_trial.meta.truth
    assert back.meta.object == "box"
    assert list(back.phase[:3]) == list(small_trial.phase[:3])
    assert (back.fresh == small_trial.fresh).all()


def test_theta_is_derived_from_quaternions_despite_sign_flips(tmp_path, log, small_trial):
    rows = list(csv.reader(log.open()))
    header = rows[0]
    drop = header.index("theta")
    with (tmp_path / "q.csv").open("w", newline="") as f:
        w = csv.writer(f)
        for row in rows:
            w.writerow(row[:drop] + row[drop + 1 :])
    shutil.copy(log.with_suffix(".json"), tmp_path / "q.json")
    back = read_trial(tmp_path / "q.csv")
    fresh = small_trial.fresh
    # Tilt from orientation is relative to the first sample (the rest pose).
    rel_back = back.theta[fresh] - back.theta[0]
    rel_true = small_trial.theta[fresh] - small_trial.theta[0]
    assert np.max(np.abs(rel_back - rel_true)) < 1e-6
    assert np.isnan(back.theta[~fresh]).all()  # dropped frames stay marked, not filled


def _rewrite(log: Path, edit) -> Path:
    rows = list(csv.reader(log.open()))
    edit(rows)
    with log.open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    return log


def _set(rows, line, column, value):
    rows[line - 1][rows[0].index(column)] = value


def _drop(rows, *names):
    keep = [i for i, h in enumerate(rows[0]) if h not in names]
    rows[:] = [[row[i] for i in keep] for row in rows]


CSV_ERRORS = [
    ("missing column", lambda r: _drop(r, "fy"), "missing column.*fy"),
    ("nan", lambda r: _set(r, 40, "fx", "nan"), "line 40: column 'fx'.*NaN"),
    ("inf", lambda r: _set(r, 41, "pz", "inf"), "line 41: column 'pz'.*NaN/inf"),
    ("text", lambda r: _set(r, 42, "fz", "abc"), "line 42: column 'fz': not a number"),
    ("time", lambda r: _set(r, 50, "t", r[48][0]), "line 50: column 't': time does not"),
    (
        "quaternion",
        lambda r: (
            [_set(r, 60, q, "0") for q in ("qw", "qx", "qy", "qz")]
            + [_set(r, 60, "tag_visible", "1")]
        ),
        "line 60: columns qw..qz: zero-norm",
    ),
    ("no tilt", lambda r: _drop(r, "theta", "qw", "qx", "qy", "qz"), "need a 'theta' column"),
    ("phase", lambda r: _set(r, 70, "phase", "pushing"), "line 70: column 'phase'"),
]


@pytest.mark.parametrize("name,edit,message", CSV_ERRORS, ids=[c[0] for c in CSV_ERRORS])
def test_csv_validation_errors(log, name, edit, message):
    _rewrite(log, edit)
    with pytest.raises(TrialFormatError, match=message) as err:
        read_trial(log)
    assert str(log) in str(err.value)


JSON_ERRORS = [
    ("zero axis", lambda j: j["pivot"].update(axis=[0, 0, 0]), "zero length"),
    ("format", lambda j: j.update(format="other/2"), "'format' must be"),
    ("bad com", lambda j: j.update(com_xy=[0.6]), "'com_xy'"),
    ("bad point", lambda j: j["pivot"].update(point=[0, 1]), "pivot.point"),
    ("com beyond pivot", lambda j: j.update(com_xy=[0.7, 0.0]), "d must be > 0"),
    ("tool mass", lambda j: j.update(tool_mass=-0.3), "'tool_mass' must be"),
]


@pytest.mark.parametrize("name,edit,message", JSON_ERRORS, ids=[c[0] for c in JSON_ERRORS])
def test_sidecar_validation_errors(log, name, edit, message):
    side = log.with_suffix(".json")
    data = json.loads(side.read_text())
    edit(data)
    side.write_text(json.dumps(data))
    with pytest.raises(TrialFormatError, match=message):
        read_trial(log)


def test_invalid_json_and_missing_sidecar(log):
    side = log.with_suffix(".json")
    side.write_text("{not json")
    with pytest.raises(TrialFormatError, match="line 1: invalid JSON"):
        read_trial(log)
    side.unlink()
    with pytest.raises(TrialFormatError, match="sidecar not found"):
        read_trial(log)


def test_too_few_samples_in_contact(log):
    def flatten(rows):
        for row in rows[1:]:
            for c in ("fx", "fy", "fz"):
                row[rows[0].index(c)] = "0.001"

    _rewrite(log, flatten)
    with pytest.raises(TrialFormatError, match="samples in contact"):
        read_trial(log)


def test_cli_bad_input_is_one_line_exit_2_nothing_written(log, tmp_path, capsys):
    _rewrite(log, lambda r: _set(r, 40, "fx", "nan"))
    plot = tmp_path / "fit.png"
    assert main(["estimate", str(log), "--plot", str(plot)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "line 40" in err and "Traceback" not in err
    assert not plot.exists()
    assert main(["estimate", str(tmp_path / "missing.csv")]) == 2
    assert "file not found" in capsys.readouterr().err


@pytest.mark.parametrize("given", ["run_eta0.65", "run_eta0.65.csv", "run_eta0.65.json"])
def test_stem_paths_keep_dots_in_the_name(given):
    assert stem_paths(Path("out") / given) == (
        Path("out/run_eta0.65.csv"),
        Path("out/run_eta0.65.json"),
    )


def test_tilt_age_column_round_trips_and_rejects_negative_ages(tmp_path):
    trial = make_trial(SyntheticObject(), SyntheticConfig(), seed=3)
    trial.tilt_age = np.full(len(trial), 0.031)
    csv_path, _ = write_trial(trial, tmp_path / "aged")
    back = read_trial(csv_path)
    np.testing.assert_allclose(back.tilt_age, 0.031)
    text = csv_path.read_text().splitlines()
    col = text[0].split(",").index("tilt_age")
    cells = text[5].split(",")
    cells[col] = "-0.01"
    text[5] = ",".join(cells)
    csv_path.write_text("\n".join(text) + "\n")
    with pytest.raises(TrialFormatError, match="line 6: column 'tilt_age': negative age"):
        read_trial(csv_path)


def test_rows_before_the_first_frame_have_no_age_and_still_write(tmp_path):
    """Online, the tilt age is inf until the camera's first frame: those rows carry no
    measurement (tag_visible 0), so the log writes them readable and the reader skips them."""
    trial = make_trial(SyntheticObject(), SyntheticConfig(), seed=3)
    trial.tilt_age = np.full(len(trial), 0.031)
    trial.tag_visible = trial.fresh.copy()
    trial.tilt_age[:4], trial.tag_visible[:4] = np.inf, False
    csv_path, _ = write_trial(trial, tmp_path / "first_frames")
    back = read_trial(csv_path)
    np.testing.assert_array_equal(back.fresh, trial.fresh)
    np.testing.assert_allclose(back.tilt_age[4:], 0.031)
    trial.tag_visible[0] = True  # a fresh tilt with no age is a logging fault
    with pytest.raises(ValueError, match="not finite on a row with a fresh tilt"):
        write_trial(trial, tmp_path / "bad")


def test_tool_mass_round_trips_and_is_optional(tmp_path, small_trial):
    assert small_trial.meta.tool_mass is None
    write_trial(small_trial, tmp_path / "plain")
    assert "tool_mass" not in json.loads((tmp_path / "plain.json").read_text())
    heavy = copy.deepcopy(small_trial)
    heavy.meta.tool_mass = 0.321
    write_trial(heavy, tmp_path / "tool")
    assert read_trial(tmp_path / "tool.csv").meta.tool_mass == pytest.approx(0.321)


def test_tag_position_columns_round_trip(tmp_path, small_trial):
    trial = copy.copy(small_trial)
    trial.tag_p = np.column_stack([np.linspace(0.6, 0.61, len(trial)), np.zeros((len(trial), 2))])
    csv_path, _ = write_trial(trial, tmp_path / "posed")
    back = read_trial(csv_path)
    np.testing.assert_allclose(back.tag_p, trial.tag_p, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize(
    "drop, message",
    [(("qw", "qx", "qy", "qz"), "need the quaternion columns"), (("tag_pz",), "needs all of")],
)
def test_tag_position_without_its_orientation_is_bad_input(tmp_path, small_trial, capsys, drop,
                                                           message):  # fmt: skip
    trial = copy.copy(small_trial)
    trial.tag_p = np.zeros((len(trial), 3))
    csv_path, _ = write_trial(trial, tmp_path / "posed")
    rows = list(csv.reader(csv_path.open()))
    keep = [i for i, name in enumerate(rows[0]) if name not in drop]
    with csv_path.open("w", newline="") as f:
        csv.writer(f).writerows([[row[i] for i in keep] for row in rows])
    with pytest.raises(TrialFormatError, match=message):
        read_trial(csv_path)
    plot = tmp_path / "fit.png"
    assert main(["estimate", str(csv_path), "--plot", str(plot)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tag_p" in err and not plot.exists()
