"""The fit plot: it is written, and it shows the estimate's warnings."""

import numpy as np

from tipdrake.estimation.estimate import estimate
from tipdrake.plots import plot_fit, warning_lines
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial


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
