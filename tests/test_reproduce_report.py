"""report.md is computed from results.csv: re-derive rows by hand from a small synthetic CSV.

No simulation here: the CSV is written by hand with a subset of the columns (the reader
treats missing columns as missing cells), so every expected number below is arithmetic on
the values in the CSV text.
"""

import math

import numpy as np
import pytest

from tipdrake import paper
from tipdrake.objects import OBJECTS
from tipdrake.reproduce.report import group_rows, headline_table, render_report, table_box
from tipdrake.reproduce.results import COLUMNS, empty_row, read_results, write_results

TS_BOX = math.atan2(0.0462, 0.14624)

# Box at eta 0.1 (two seeds, both ok), heart at eta 0.5 refused by safety with an estimate,
# flashlight at eta 0.1 errored without one; constant on the box at eta 0.1.
HEADER = (
    "object,eta,controller,seed,status,reason,push_mass_kg,push_z_c_m,push_theta_star_rad,"
    "retract_mass_kg,retract_z_c_m,retract_theta_star_rad,combined_mass_kg,combined_z_c_m,"
    "combined_theta_star_rad,combined_mass_ci95_lo_kg,combined_mass_ci95_hi_kg,"
    "truth_mass_kg,truth_z_c_m,truth_theta_star_rad,cycle_s,fit_ms"
)
ROWS = [
    f"box,0.1,mpc,0,ok,,0.640,0.1470,0.3040,0.668,0.1450,0.3090,0.650,0.1460,0.3060,"
    f"0.640,0.660,0.658,0.14624,{TS_BOX!r},10.0,12.0",
    f"box,0.1,mpc,1,ok,,0.642,0.1472,0.3038,0.670,0.1452,0.3088,0.654,0.1462,0.3062,"
    f"0.650,0.659,0.658,0.14624,{TS_BOX!r},10.4,14.0",
    f"box,0.1,constant,0,ok,,,,,,,,0.657,0.1463,0.3059,0.65,0.66,0.658,0.14624,{TS_BOX!r},"
    "30.0,11.0",
    "heart,0.5,mpc,0,refused,safety: tilt 20.5 deg within 0.5 deg of theta*,,,,,,,"
    "0.2200,0.1000,0.4100,,,0.219,0.0980,0.4186,6.0,9.0",
    "flashlight,0.1,mpc,0,error,RuntimeError: boom,,,,,,,,,,,,,,,,",
]


@pytest.fixture
def results_csv(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text("\n".join([HEADER, *ROWS]) + "\n")
    return path


def _line(table: str, first_cells: str) -> list[str]:
    """The cells of the markdown table row that starts with `first_cells`."""
    for line in table.splitlines():
        if line.startswith(f"| {first_cells}"):
            return [c.strip() for c in line.strip("|").split("|")]
    raise AssertionError(f"no row starting with {first_cells!r} in\n{table}")


def test_headline_row_rederived_from_csv(results_csv):
    rows = read_results(results_csv)
    cells = _line(headline_table(rows), "box | 0.1 |")
    # Two seeds: mean and sample SD of (estimate - truth) / truth, in percent.
    rel_m = [100 * (0.650 - 0.658) / 0.658, 100 * (0.654 - 0.658) / 0.658]
    mean, sd = np.mean(rel_m), np.std(rel_m, ddof=1)
    assert cells[2] == "ok 2/2"
    assert cells[3] == f"{mean:+.2f} ± {sd:.2f} %"
    rel_z = [100 * (0.1460 - 0.14624) / 0.14624, 100 * (0.1462 - 0.14624) / 0.14624]
    assert cells[4] == f"{np.mean(rel_z):+.2f} ± {np.std(rel_z, ddof=1):.2f} %"
    # Truth 0.658 kg inside [0.640, 0.660] and [0.650, 0.659]; no z_c or theta* CI columns.
    assert cells[6] == "2/2, —, —"
    assert cells[7] == "10.2 ± 0.3"
    assert cells[9] == f"{paper.timing('box', 0.1).cycle_s:.1f}"


def test_refused_and_error_runs_are_shown_not_counted(results_csv):
    table = headline_table(read_results(results_csv))
    heart = _line(table, "heart | 0.5 |")
    assert heart[2].startswith("refused: safety: tilt 20.5 deg")
    assert heart[3] == f"({100 * (0.2200 - 0.219) / 0.219:+.2f} %)"
    flashlight = _line(table, "flashlight | 0.1 |")
    assert flashlight[2] == "error: RuntimeError: boom"
    assert flashlight[3] == "—"
    assert flashlight[8] == paper.error_claim("flashlight", 0.1)


def test_table_one_layout_matches_paper(results_csv):
    table = table_box(read_results(results_csv))
    truth = _line(table, "**Ground truth**")
    assert truth[1:] == ["0.658", "0.658", "14.624", "14.624", "17.532", "17.532"]
    push = _line(table, "Push phase")
    assert push[1] == f"{np.mean([0.640, 0.642]):.3f} ± {np.std([0.640, 0.642], ddof=1):.3f}"
    assert push[2] == "0.622" and push[4] == "14.710" and push[6] == "17.435"
    abs_err = _line(table, "Absolute error")
    dz = [100 * (0.1460 - 0.14624), 100 * (0.1462 - 0.14624)]
    assert abs_err[3] == f"{np.mean(dz):.3f} ± {np.std(dz, ddof=1):.3f}"
    assert _line(table, "Relative error")[2] == "2.618 % (abs.)"


def test_report_has_every_table_and_mpc_vs_constant(results_csv):
    text = render_report(read_results(results_csv))
    for heading in ("Table I", "Table II", "Table III", "Errors per phase", "MPC vs constant"):
        assert heading in text
    ratio = np.mean([10.0, 10.4]) / 30.0
    assert _line(text, "box | 0.1 | ok 2/2 / ok")[5] == f"{ratio:.2f}"
    times = _line(text, "box | 0.1 | 13.0")  # mean fit time of the two MPC runs
    assert times[3] == "12.08"


def test_groups_follow_paper_object_order(results_csv):
    keys = list(group_rows(read_results(results_csv)))
    assert [k[0] for k in keys] == ["box", "box", "heart", "flashlight"]


def test_results_round_trip(tmp_path):
    row = empty_row("box", 0.65, "mpc", 2)
    row.update(status="refused", reason='safety: "x", y', combined_mass_kg=0.5, toppled=True)
    write_results([row], tmp_path / "r.csv")
    (back,) = read_results(tmp_path / "r.csv")
    assert back["reason"] == 'safety: "x", y'
    assert back["combined_mass_kg"] == 0.5 and back["seed"] == 2 and back["toppled"] is True
    assert math.isnan(back["cycle_s"])
    assert (tmp_path / "r.csv").read_text().splitlines()[0] == ",".join(COLUMNS)


def test_paper_numbers_match_the_simulated_objects():
    """Table II as transcribed agrees with the objects the simulation is built from."""
    for name, truth in paper.GROUND_TRUTH.items():
        info = OBJECTS[name]
        assert info.mass == pytest.approx(truth.mass_kg, abs=5e-4)
        assert 100 * info.z_c == pytest.approx(truth.z_c_cm, abs=0.01)
        assert np.rad2deg(info.theta_star) == pytest.approx(truth.theta_star_deg, abs=0.01)
    push, retract, mean = (paper.BOX_PHASES[k] for k in ("push", "retract", "mean"))
    assert (push.mass_kg + retract.mass_kg) / 2 == pytest.approx(mean.mass_kg, abs=1e-3)
    assert paper.timing("flashlight", 0.1).cycle_s is None
    assert paper.timing("box", 0.3) is None and paper.error_claim("box", 0.3) is None
