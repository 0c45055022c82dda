"""The reproduction's figures and re-rendering from a results directory (no simulation: the
rows are made up and the trial log comes from the synthetic generator)."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from tipdrake import paper
from tipdrake.objects import OBJECTS
from tipdrake.reproduce.__main__ import main as reproduce_main
from tipdrake.reproduce.figures import make_figures, representative
from tipdrake.reproduce.pipeline import render_outputs
from tipdrake.reproduce.results import empty_row, write_results
from tipdrake.reproduce.sweep import RunSpec
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial
from tipdrake.trial import write_trial


def _rows(with_log: str) -> list[dict]:
    rng = np.random.default_rng(3)
    rows = []
    for obj in paper.OBJECTS:
        info = OBJECTS[obj]
        for eta in paper.ETAS:
            for ctrl in ("mpc", "constant"):
                r = empty_row(obj, eta, ctrl, 0)
                err = 1.0 + 0.02 * eta * rng.standard_normal(3)
                r.update(
                    status="ok",
                    truth_mass_kg=info.mass,
                    truth_z_c_m=info.z_c,
                    truth_theta_star_rad=info.theta_star,
                    combined_mass_kg=info.mass * err[0],
                    combined_z_c_m=info.z_c * err[1],
                    combined_theta_star_rad=info.theta_star * err[2],
                    cycle_s=(2.0 if ctrl == "constant" else 1.0) * (5 + 3 * info.mass) * (1 - eta),
                )
                if obj == "box" and eta == 0.1 and ctrl == "mpc":
                    r["trial"] = with_log
                rows.append(r)
    return rows


def _png_size(path) -> tuple[int, int]:
    image = mpimg.imread(path)
    return image.shape[1], image.shape[0]


@pytest.mark.slow
def test_figures_and_report_from_a_results_dir(tmp_path):
    name = RunSpec("box", 0.1, "mpc", 0).name
    write_trial(make_trial(SyntheticObject(), SyntheticConfig(eta=0.1), seed=1), tmp_path / name)
    rows = _rows(name)
    assert representative(rows)["trial"] == name
    written = make_figures(rows, tmp_path)
    assert written == [
        "fig_live.png",
        "fig_fit.png",
        "fig_error_abs.png",
        "fig_error_rel.png",
        "fig_cycle_vs_mass.png",
    ]
    for figure in written:
        width, height = _png_size(tmp_path / figure)
        assert width >= 800 and height >= 400

    write_results(rows, tmp_path / "results.csv")
    report = render_outputs(tmp_path).read_text()
    for figure in written:
        assert f"]({figure})" in report
    assert "| monitor | 0.65 | ok |" in report


def test_readme_table_command(tmp_path, capsys):
    write_results(_rows(""), tmp_path / "results.csv")
    assert reproduce_main(["--readme-table", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert table.startswith("| Object | η | status |")
    assert len([line for line in table.splitlines() if line.startswith("| ")]) == 1 + 12
    assert reproduce_main(["--readme-table", str(tmp_path / "nowhere")]) == 2
    assert "not found" in capsys.readouterr().err
