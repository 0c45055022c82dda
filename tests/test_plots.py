"""The fit plot: it is written, and it shows the estimate's warnings. The probe plot shows
the edges from above, the CoM height from the side and each edge's theta* in a table."""

import matplotlib.pyplot as plt
import numpy as np

from tipdrake.estimation.estimate import estimate
from tipdrake.estimation.probe_fit import estimate_probe
from tipdrake.plots import plot_fit, plot_probe, probe_figure, warning_lines
from tipdrake.probe import Probe, Width
from tipdrake.synthetic import (
    SyntheticBlock,
    SyntheticConfig,
    SyntheticObject,
    make_trial,
    probe_trials,
)


def _posed(declared_offset: float):
    cfg = SyntheticConfig(eta=0.3, log_quaternion=True, log_tag_position=True)
    trial = make_trial(SyntheticObject(), cfg, seed=2)
    trial.meta.pivot_point = trial.meta.pivot_point + np.array([0.0, 0.0, declared_offset])
    return estimate(trial)


def test_the_fit_plot_shows_the_warnings(tmp_path):
    clean, off = _posed(0.0), _posed(0.010)
    assert warning_lines(clean) == []
    lines = warning_lines(off)
    assert any(line.startswith("warning pivot_point: the tag's poses put") for line in lines)
    assert all(len(line) <= 80 for line in lines)
    for name, e in (("clean", clean), ("off", off)):
        path = tmp_path / f"{name}.png"
        plot_fit(e, path, title=name)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_probe_plot_shows_the_edges_the_com_height_and_each_theta_star(tmp_path):
    block = SyntheticBlock()
    truth = {"mass": block.mass, "com": list(block.com)}
    trials = probe_trials(block, cfg=SyntheticConfig(speed=0.02))
    probe = Probe([""] * 3, trials, [Width(0, 1, block.size_y, 3e-4)], "b", truth)
    est = estimate_probe(probe)
    fig = probe_figure(est, probe, title="block")
    top, side, table_ax = fig.axes
    # the side view is the first push's plane (along y): the CoM at its height
    x, z = next(line.get_xydata()[0] for line in side.lines if line.get_marker() == "+")
    assert (x, z) == (1e3 * est.com[1], 1e3 * est.com[2])
    (table,) = table_ax.tables
    cells = {(r, c): cell.get_text().get_text() for (r, c), cell in table.get_celld().items()}
    for k, row in enumerate(est.trials):
        assert cells[(k + 1, 3)] == f"{np.rad2deg(row['theta_star']):.2f}°"
    plt.close(fig)
    path = plot_probe(est, probe, tmp_path / "probe.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
