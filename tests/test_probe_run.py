"""A probe in simulation (tipdrake.probe_run): three closed-loop pushes on the box's -y, +y
and -x faces give its mass and its 3-D CoM with no planar-CoM prior, in W and in the
box's own model frame."""

import json

import numpy as np
import pytest

from tipdrake.commands.simulate import object_scenario
from tipdrake.probe import read_probe
from tipdrake.probe_plan import plan_probe
from tipdrake.probe_run import run_probe
from tipdrake.station import PlanarPose

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def probed():
    base = object_scenario("box", "--object")
    # The coarse fingertip mesh and a short start gap: the same pushes, a third of the time.
    base.fingertip_mesh_resolution = 0.012
    base.start_gap = 0.003
    plan = plan_probe(base, placement=PlanarPose(x=0.5))
    return run_probe(plan, seed=3)


def test_three_pushes_give_the_mass_and_the_com(probed):
    """Accuracy on the coarse mesh; the intervals' coverage at the default (4 mm) mesh is
    benchmarks/bench_probe.py's figure, since the coarse contact is less faithful than the
    intervals assume: here the truth lies within twice their half-width."""
    assert [p.status for p in probed.pushes] == ["ok"] * 3 and not probed.toppled
    est = probed.estimate
    assert est.ok, est.reason
    truth = probed.probe.truth
    lo, hi = est.mass_ci95
    assert abs(est.mass / truth["mass"] - 1) < 0.03
    assert abs(est.mass - truth["mass"]) < (hi - lo)
    for c, (lo, hi), t in zip(est.com, est.com_ci95, truth["com"], strict=True):
        assert abs(c - t) < 0.003 and abs(c - t) < (hi - lo)
    # The CoM in the SDF's own frame, for comparing with a CAD model.
    np.testing.assert_allclose(probed.com_object(), probed.com_object_truth, atol=0.003)
    for push in probed.pushes:
        assert 0 < push.tilt_rms < np.radians(1.0)


def test_the_probe_set_round_trips_through_probe_json(probed, tmp_path):
    from tipdrake.cli import main
    from tipdrake.probe import write_probe

    probe = probed.probe
    path = write_probe(probe.trials, tmp_path / "PROBE.json", probe.widths, "box", probe.truth)
    again = read_probe(path)
    assert all(t.meta.com_xy is None and t.meta.truth is None for t in again.trials)
    assert main(["estimate", str(path), "--json"]) == 0


def test_cli_runs_a_probe_and_writes_the_set(tmp_path, capsys):
    out, scenario = tmp_path / "probe", tmp_path / "fast.yaml"
    scenario.write_text("object: box\nfingertip_mesh_resolution: 0.012\nstart_gap: 0.003\n")
    argv = ["probe", "--scenario", str(scenario), "--faces", "-y,+y", "--seed", "1"]
    argv += ["--out", str(out)]
    assert main_json(argv, capsys)["status"] == "ok"
    assert (out / "PROBE.json").is_file() and (out / "probe.png").is_file()
    assert len(read_probe(out / "PROBE.json").trials) == 2


def main_json(argv, capsys) -> dict:
    from tipdrake.cli import main

    code = main([*argv, "--json"])
    result = json.loads(capsys.readouterr().out)
    assert code == (0 if result["status"] == "ok" else 1)
    # Two opposite faces: m, one planar coordinate and the height; x is not observed.
    assert result["com"][0] is None and result["com_object"][0] is None
    assert result["com"][1] is not None and result["com"][2] is not None
    return result
