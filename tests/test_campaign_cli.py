"""`tipdrake campaign`: bad input is refused before anything is written, a campaign resumes
where it stopped, and the local and Ray engines give the same rows for the same seed."""

from __future__ import annotations

import json

import pytest

from tipdrake.campaign import store
from tipdrake.cli import main

# Two catalogue-box trials under the MPC controller (short cycles); seed 2 draws both
# feasible, so both run in Drake.
SMALL = ["--seed", "2", "--objects", "box", "--jobs", "1"]
TIMING = {"wall_s"}  # the only columns that may differ between two runs of one trial


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n", "0"], "--n must be a positive number of trials, got 0"),
        (["--n", "2", "--objects", "box,teapot"], "--objects 'box,teapot': expected random"),
        (["--n", "2", "--jobs", "0"], "--jobs must be positive, got 0"),
        (["--n", "2", "--address", "auto"], "--address is for --engine ray"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(extra, message, tmp_path, capsys):
    out = tmp_path / "campaign"
    assert main(["campaign", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_another_campaigns_directory_is_refused_untouched(tmp_path, capsys):
    out = tmp_path / "c"
    store.open_campaign(out, {"seed": 9, "objects": "box", "faults": False, "n": 2})
    before = (out / store.MANIFEST).read_text()
    assert main(["campaign", "--n", "2", *SMALL, "--out", str(out)]) == 2
    assert "holds a campaign with other settings (seed)" in capsys.readouterr().err
    assert (out / store.MANIFEST).read_text() == before


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    """Trial 0 alone, then resumed to two trials: the rerun runs trial 1 only."""
    out = tmp_path_factory.mktemp("local") / "c"
    assert main(["campaign", "--n", "1", *SMALL, "--out", str(out)]) == 0
    first = (out / store.ROWS_DIR / "000000.parquet").stat().st_mtime_ns
    assert main(["campaign", "--n", "2", *SMALL, "--out", str(out), "--json"]) == 0
    assert (out / store.ROWS_DIR / "000000.parquet").stat().st_mtime_ns == first
    return out


@pytest.mark.slow
def test_a_small_campaign_resumes_and_reports(local_campaign, capsys):
    rows = store.read_results(local_campaign)
    assert [r["index"] for r in rows] == [0, 1]
    for r in rows:
        assert r["status"] == "ok" and not r["toppled"], r["reason"]
        assert abs(r["mass_err"]) < 0.05 and abs(r["z_c_err"]) < 0.05
        assert r["margin_deg"] > 0 and r["wall_s"] > 0
    report = (local_campaign / "report.md").read_text()
    assert "**Toppled: 0** of 2" in report
    assert (local_campaign / "errors.png").is_file()


@pytest.mark.slow
def test_ray_gives_the_local_engines_rows(local_campaign, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    argv = ["campaign", "--n", "2", *SMALL[:-2], "--engine", "ray", "--jobs", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    local = store.read_results(local_campaign)
    remote = store.read_results(out)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in TIMING} for r in rows]  # noqa: E731
    assert json.dumps(strip(remote), sort_keys=True, default=str) == json.dumps(
        strip(local), sort_keys=True, default=str
    )
