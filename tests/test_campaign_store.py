"""A campaign directory: rows written whole or not at all, resumes that skip finished trials
and refuse other settings, and a report built from whatever rows are there."""

import json
import math

import pyarrow.parquet as pq
import pytest

from tipdrake.campaign import store
from tipdrake.campaign.plan import draw_spec
from tipdrake.campaign.report import summary, write_report
from tipdrake.campaign.run_spec import fault_outcome, reason_code
from tipdrake.errors import UsageError

SETTINGS = {"seed": 1, "objects": "random", "faults": True}


def _row(index: int, **values) -> dict:
    """A finished row as run_spec makes it, with made-up outcomes."""
    row = draw_spec(1, index, (), True).params()
    row.update(
        stage="run", status="ok", reason="", reason_code="", toppled=False, eta_applied=0.3,
        mass_true=1.0, z_c_true=0.1, d_true=0.05, theta_star_true=26.0,
        mass_est=1.01, z_c_est=0.099, theta_star_est=26.1,
        mass_err=0.01, z_c_err=-0.01, theta_star_err=0.004,
        mass_covered=True, z_c_covered=False, max_theta_deg=20.0, margin_deg=6.0,
        table_friction_true=row["table_friction"], cycle_s=9.0, sim_s=12.0, wall_s=20.0,
        safety_code="", fault_reached=row["fault"] != "none", warnings="",
    )  # fmt: skip
    row.update(values)
    row["reason_code"] = reason_code(row["stage"], row["reason"], row["safety_code"])
    row["fault_outcome"] = fault_outcome(row)
    return row


def test_rows_resume_and_merge_in_index_order(tmp_path):
    out = tmp_path / "c"
    store.open_campaign(out, {**SETTINGS, "n": 3})
    for i in (2, 0):
        store.write_row(out, _row(i))
    assert store.finished(out) == {0, 2}
    assert not list((out / store.ROWS_DIR).glob("*.tmp*"))  # renamed into place
    store.open_campaign(out, {**SETTINGS, "n": 5})  # a larger n extends the same campaign
    assert json.loads((out / store.MANIFEST).read_text())["n"] == 5
    table = store.merge(out)
    assert table.column("index").to_pylist() == [0, 2]
    assert pq.read_table(out / store.RESULTS).num_rows == 2
    assert [r["index"] for r in store.read_results(out)] == [0, 2]


def test_a_resume_with_other_settings_or_a_foreign_directory_is_refused(tmp_path):
    out = tmp_path / "c"
    store.open_campaign(out, {**SETTINGS, "n": 3})
    with pytest.raises(UsageError, match=r"other settings \(faults, seed\)"):
        store.open_campaign(out, {**SETTINGS, "seed": 2, "faults": False, "n": 3})
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match="not a campaign directory"):
        store.open_campaign(other, {**SETTINGS, "n": 3})
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]


def test_outcomes_and_reasons_are_tallied():
    assert reason_code("before_motion", "would slide before it tips (mu 0.3)") == (
        "before motion: would slide"
    )
    assert reason_code("run", "safety: force 56 N above the cap", "FORCE_CAP") == (
        "safety: force_cap"
    )
    assert reason_code("run", "the object toppled") == "toppled"
    assert reason_code("run", "") == ""
    base = {"fault": "ft_spike", "toppled": False, "stage": "run", "fault_reached": True}
    assert fault_outcome({**base, "status": "refused"}) == "stopped"
    ok = {**base, "status": "ok", "mass_err": 0.01, "z_c_err": -0.02, "warnings": ""}
    assert fault_outcome(ok) == "harmless"
    assert fault_outcome({**ok, "warnings": "tilt_gap,force_spikes"}) == "reported"
    assert fault_outcome({**ok, "warnings": "tilt_gap", "z_c_err": 0.08}) == "undetected"
    # a sliding table that held has no warning of its own: survived, not reported
    assert fault_outcome({**ok, "fault": "slide", "warnings": ""}) == "harmless"
    assert fault_outcome({**ok, "z_c_err": 0.08}) == "undetected"
    assert fault_outcome({**ok, "fault_reached": False}) == "not reached"
    assert fault_outcome({**base, "status": "refused", "toppled": True}) == "toppled"
    assert fault_outcome({**base, "fault": "none", "status": "ok"}) == ""


def test_the_report_counts_outcomes_and_draws_its_figures(tmp_path):
    rows = [_row(i) for i in range(6)]
    rows.append(_row(6, stage="before_motion", status="refused", reason="would slide (mu)"))
    rows.append(
        _row(
            7,
            status="refused",
            reason="safety: frozen",
            safety_code="WRENCH_STALE",
            mass_err=math.nan,
            z_c_err=math.nan,
        )  # fmt: skip
    )
    s = summary(rows)
    assert (s["trials"], s["accepted"], s["toppled"]) == (8, 6, 0)
    assert (s["refused_before_motion"], s["refused_during_run"]) == (1, 1)
    assert s["error_median"]["mass"] == pytest.approx(0.01)
    assert s["coverage"] == {"mass": 1.0, "z_c": 0.0}
    assert s["smallest_margin_deg"] == pytest.approx(6.0)
    path = write_report(rows, tmp_path, SETTINGS)
    text = path.read_text()
    assert "**Toppled: 0** of 8" in text
    assert "before motion: would slide | 1" in text and "safety: wrench_stale | 1" in text
    for name in ("errors.png", "accuracy.png", "refusals.png"):
        assert (tmp_path / name).stat().st_size > 10_000
        assert f"]({name})" in text
