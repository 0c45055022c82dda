"""`tipdrake probe` in simulation, end to end: three closed-loop pushes on the box's -y, +y
and -x faces give its mass and its 3-D CoM with no planar-CoM prior, in W and in the box's
own model frame, and the probe set it writes estimates the same from disk."""

import contextlib
import io
import json

import numpy as np
import pytest

from tipdrake.cli import main
from tipdrake.estimation.probe_fit import estimate_probe
from tipdrake.probe import read_probe

pytestmark = pytest.mark.slow

# The coarse fingertip mesh and a short start gap: the same pushes in a third of the time.
FAST_BOX = "object: box\nfingertip_mesh_resolution: 0.012\nstart_gap: 0.003\n"


@pytest.fixture(scope="module")
def probed(tmp_path_factory):
    root = tmp_path_factory.mktemp("probe")
    scenario = root / "fast.yaml"
    scenario.write_text(FAST_BOX)
    out = root / "out"
    argv = ["probe", "--scenario", str(scenario), "--seed", "3", "--json", "--out", str(out)]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(argv)
    return code, json.loads(stdout.getvalue()), out


def test_three_pushes_give_the_mass_and_the_com(probed):
    """Accuracy on the coarse mesh; the intervals' coverage at the default (4 mm) mesh is
    benchmarks/bench_probe.py's figure, since the coarse contact is less faithful than the
    intervals assume: here the truth lies within one interval width."""
    code, result, _ = probed
    assert code == 0 and result["status"] == "ok"
    assert [p["status"] for p in result["pushes"]] == ["ok"] * 3
    assert not any(p["toppled"] for p in result["pushes"])
    truth = result["truth"]
    lo, hi = result["mass_ci95"]
    assert abs(result["errors"]["mass"]) < 0.03 and abs(result["mass"] - truth["mass"]) < hi - lo
    for c, (lo, hi), t in zip(result["com"], result["com_ci95"], truth["com"], strict=True):
        assert abs(c - t) < 0.003 and abs(c - t) < hi - lo
    # The CoM in the SDF's own frame, for comparing with a CAD model.
    np.testing.assert_allclose(result["com_object"], result["truth_com_object"], atol=0.003)
    for push in result["pushes"]:
        assert 0 < push["tilt_rms"] < np.radians(1.0)
    assert [f["face"] for f in result["plan"]["faces"]] == ["-y", "+y", "-x"]


def test_the_written_probe_set_estimates_the_same_from_disk(probed):
    _, result, out = probed
    probe = read_probe(out / "PROBE.json")
    assert len(probe.trials) == 3 and (out / "probe.png").is_file()
    # logged as an unknown object's: no planar CoM and no truth in the sidecars
    assert all(t.meta.com_xy is None and t.meta.truth is None for t in probe.trials)
    again = estimate_probe(probe)  # from the CSVs' rounded digits
    assert again.mass == pytest.approx(result["mass"], rel=1e-6)
    np.testing.assert_allclose(again.com, result["com"], rtol=0, atol=1e-6)
