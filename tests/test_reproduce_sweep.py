"""The sweep runner and `tipdrake reproduce`: planning, progress, bad input, and one real
two-run sweep (box at eta 0.65, MPC and constant, through the spawn process pool)."""

import dataclasses
import io

import pytest

from tipdrake import paper
from tipdrake.cli import main as cli_main
from tipdrake.closed_loop import TrialConfig
from tipdrake.estimation.estimate import estimate
from tipdrake.experiments import ideal_sensors
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.reproduce.results import read_results
from tipdrake.reproduce.sweep import ProgressBar, RunSpec, plan, run_one
from tipdrake.trial import read_trial


def test_plan_quick_and_full():
    quick = plan(quick=True)
    assert len(quick) == 12 + 1  # MPC everywhere, constant on the box at Table I's eta
    assert [(s.object, s.eta) for s in quick if s.controller == "constant"] == [("box", 0.1)]
    assert {(s.object, s.eta) for s in quick} == {(o, e) for o in paper.OBJECTS for e in paper.ETAS}
    assert len(plan(True, objects=["box"], etas=[0.65])) == 2  # the pair moves to eta 0.65
    full = plan(quick=False)
    assert len(full) == 4 * 3 * 3 * 2 and {s.seed for s in full} == {0, 1, 2}
    assert len({s.name for s in full}) == len(full)
    assert all("." not in s.name for s in full)  # a dot would read as the log's suffix
    assert full[0].object == "monitor" and full[0].controller == "constant"  # longest first
    assert len(plan(True, objects=["heart"], etas=[0.5], seeds=2)) == 2
    ideal = plan(True, objects=["box"], etas=[0.5], noiseless=True)
    assert all(s.noiseless and s.name.endswith("_ideal") for s in ideal)


def test_ideal_sensors_zero_every_random_error_and_leave_the_config_alone():
    config = TrialConfig()
    ideal = ideal_sensors(config)
    noise = ideal.scenario.ft_sensor.noise_config()
    assert all(getattr(noise, f.name) == 0.0 for f in dataclasses.fields(WrenchNoiseConfig))
    tilt = ideal.tilt_noise
    assert (tilt.sd_deg, tilt.zero_offset_deg, tilt.drop_prob, tilt.flip_prob) == (0, 0, 0, 0)
    assert tilt.rate_hz == config.tilt_noise.rate_hz  # only errors go, not the frame rate
    assert config.scenario.ft_sensor.noise_config() == WrenchNoiseConfig()
    assert config.tilt_noise == TiltNoiseConfig()


def test_progress_bar_plain_lines_and_tty_redraw():
    plain = io.StringIO()
    bar = ProgressBar(2, stream=plain)
    bar.update("box_eta0p1_mpc_s0", 3.0, "push")
    row = {"object": "box", "eta": 0.1, "controller": "mpc", "seed": 0}
    bar.finish_run({**row, "status": "refused", "reason": "safety: x"})
    bar.close()
    assert plain.getvalue().startswith("[1/2] box_eta0p1_mpc_s0: refused (safety: x)")
    assert "\r" not in plain.getvalue()

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = ProgressBar(2, stream=tty)
    bar.update("box_eta0p1_mpc_s0", 3.0, "push")
    bar.finish_run({**row, "status": "ok", "reason": ""})
    bar.close()
    frames = tty.getvalue().split("\r")[1:]
    assert "box_eta0p1_mpc_s0 push 3s" in frames[0]
    assert frames[-1].startswith("[############............] 1/2 (0 not ok)")
    assert tty.getvalue().endswith("\n")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--jobs", "0"], "--jobs 0"),
        (["--seeds", "0"], "--seeds 0"),
        (["--objects", "box,teapot"], "teapot"),
        (["--etas", "0.1,1.5"], "eta '1.5': must be between 0 and 1"),
        (["--etas", "a"], "eta 'a': not a number"),
    ],
)
def test_cli_rejects_bad_input(argv, message, capsys, tmp_path):
    assert cli_main(["reproduce", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "results.csv").exists()


def test_failed_run_becomes_an_error_row():
    row = run_one(RunSpec("no_such_object", 0.1))
    assert row["status"] == "error" and "no_such_object" in row["reason"]


def test_quick_box_sweep_end_to_end(tmp_path, capsys):
    """Real closed-loop runs in worker processes; the report, figures and the rows'
    re-derivation from the saved logs."""
    out = tmp_path / "out"
    argv = ["reproduce", "--quick", "--objects", "box", "--etas", "0.65", "--out", str(out)]
    assert cli_main(argv) == 0
    assert "2 runs (2 ok)" in capsys.readouterr().out
    rows = {r["controller"]: r for r in read_results(out / "results.csv")}
    assert set(rows) == {"mpc", "constant"}
    for r in rows.values():
        assert r["status"] == "ok" and not r["toppled"]
        assert abs(r["rel_error_mass"]) < 0.03 and abs(r["rel_error_z_c"]) < 0.10
        # The row is the offline refit of the saved log: re-derive it from the file.
        again = estimate(read_trial(out / f"{r['trial']}.csv"))
        assert again.combined.mass == pytest.approx(r["combined_mass_kg"], rel=1e-3)
        assert again.combined.z_c == pytest.approx(r["combined_z_c_m"], rel=1e-3)
    assert rows["mpc"]["cycle_s"] < rows["constant"]["cycle_s"]
    report = (out / "report.md").read_text()
    assert "| box | 0.65 | ok |" in report and "## MPC vs constant speed" in report
    for figure in ("fig_live.png", "fig_fit.png", "fig_error_rel.png", "fig_cycle_vs_mass.png"):
        assert (out / figure).stat().st_size > 10_000
