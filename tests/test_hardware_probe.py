"""`tipdrake run --probe` on loopback: the plan and each face's instructions come first, the
operator confirms every face, a dry run checks the links and the first face's start
without moving the arm, and a declined face, a refused check or a fault ends the probe
stopped and reported, with the pushes already made kept."""

import copy
import io
import json
import math

import numpy as np
import pytest
from loopback_rig import emulated_rig, hardware_yaml

from tipdrake.cli import main
from tipdrake.hardware.probe import plan_hardware_probe, rapid_jointtarget, run_hardware_probe
from tipdrake.hardware.run import HardwareRunResult, LoadHardwareScenario
from tipdrake.hardware.socket_loop import free_udp_ports
from tipdrake.synthetic import SyntheticBlock, SyntheticConfig, probe_trials


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The loopback hardware scenario on free ports, and its probe plan (planned once)."""
    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path_factory.mktemp("rig"), egm, netft, tilt)
    scenario = LoadHardwareScenario(str(path))
    plan = plan_hardware_probe(scenario, ("-y", "+y", "-x"), math.radians(30))
    return path, plan, egm, netft, tilt


@pytest.fixture(scope="module")
def logs():
    """Three pushes' logs standing in for the rig's (synthetic, at a fast 20 mm/s)."""
    return probe_trials(SyntheticBlock(), cfg=SyntheticConfig(speed=0.02))


def test_jointtargets_are_rapid_literals_in_degrees():
    q = np.radians([10.0, -20.5, 30.25, 0.0, 45.0, -90.0])
    assert (
        rapid_jointtarget(q) == "[[10.00,-20.50,30.25,0.00,45.00,-90.00],[9E9,9E9,9E9,9E9,9E9,9E9]]"
    )


@pytest.mark.slow
def test_a_dry_run_prints_every_face_and_checks_the_first_without_motion(rig, tmp_path, capsys):
    path, plan, egm, netft, tilt = rig
    first = plan.pushable[0].scenario.q0
    out = tmp_path / "out"
    argv = ["run", "--scenario", str(path), "--probe", "--dry-run", "--yes", "--out", str(out)]
    with emulated_rig(egm, netft, tilt, first) as robot:
        code = main(argv)
    text = capsys.readouterr().out
    assert code == 0, text
    np.testing.assert_allclose(robot.position(), first, atol=1e-12)  # nothing moved
    for face in plan.pushable:  # each face's instructions, before its push
        assert f"arm at MoveAbsJ {rapid_jointtarget(face.scenario.q0)}" in text
    assert "push -y: OK" in text and "status: OK (dry run)" in text
    assert not out.exists()  # a dry run writes nothing


@pytest.mark.slow
def test_the_arm_away_from_the_first_faces_start_is_refused_before_motion(rig, capsys):
    path, plan, egm, netft, tilt = rig
    elsewhere = np.asarray(plan.pushable[1].scenario.q0)
    argv = ["run", "--scenario", str(path), "--probe", "--yes", "--json"]
    with emulated_rig(egm, netft, tilt, elsewhere) as robot:
        code = main(argv)
    result = json.loads(capsys.readouterr().out)
    assert code == 1 and result["status"] == "refused"
    assert (
        result["reason"].startswith("-y face: joint ")
        and "from the scenario's q0" in result["reason"]
    )
    np.testing.assert_allclose(robot.position(), elsewhere, atol=1e-12)
    assert [p["face"] for p in result["pushes"]] == ["-y"]


def test_a_declined_face_stops_the_probe_before_any_motion(rig, tmp_path, capsys, monkeypatch):
    path, *_ = rig
    monkeypatch.setattr("sys.stdin", io.StringIO("n\n"))
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--probe", "--out", str(out)]) == 1
    text = capsys.readouterr().out
    assert "-y face: object at x" in text
    assert "status: REFUSED — stopped by the operator at the -y face" in text
    assert not out.exists()


def test_bad_probe_input_is_one_line_and_exit_2(rig, capsys):
    path, *_ = rig
    for extra, message in (
        (["--faces", "-y,+q"], "unknown face '+q'"),
        (["--tool-cone", "90"], "--tool-cone 90: use 0..60 degrees"),
        (["--width-sd", "-1"], "--width-sd -1: must be a non-negative length"),
    ):
        assert main(["run", "--scenario", str(path), "--probe", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err


def test_a_fault_on_a_later_face_ends_the_probe_and_keeps_the_pushes_made(rig, logs):
    """The sequence around the one-trial runner: the first push's log is handed out as soon as
    it is in, a faulted second push ends the probe with its reason, the third face is never
    asked for, and the first motion is announced once."""
    _, plan, *_ = rig
    logs = copy.deepcopy(logs)
    asked, kept, started, calls = [], [], [], []

    def run(scenario, dry_run, progress, on_start):
        calls.append(scenario.q0)
        on_start()
        if len(calls) == 2:
            return HardwareRunResult("refused", "EGM: motors off", dry_run, None)
        return HardwareRunResult("ok", "", dry_run, None, trial=logs[len(calls) - 1])

    result = run_hardware_probe(
        plan,
        lambda text: asked.append(text) or True,
        run=run,
        on_start=lambda: started.append(True),
        on_trial=lambda k, trial: kept.append((k, trial.meta.object)),
    )
    assert result.status == "refused" and result.reason == "+y face: EGM: motors off"
    assert asked == ["-y", "+y"]
    assert calls == [plan.pushable[0].scenario.q0, plan.pushable[1].scenario.q0]
    assert kept == [(0, "box, face -y")] and started == [True]
    assert result.estimate is None


def test_every_push_in_gives_the_joint_estimate(rig, logs):
    _, plan, *_ = rig
    logs = iter(copy.deepcopy(logs))

    def run(scenario, dry_run, progress, on_start):
        # each push runs at its face's eta and with the plan's controller
        assert scenario.hardware.eta == pytest.approx(0.1)
        return HardwareRunResult("ok", "", dry_run, None, trial=next(logs))

    result = run_hardware_probe(plan, lambda text: True, run=run)
    assert result.status == "ok" and result.estimate.ok
    assert all(t.meta.com_xy is None and t.meta.truth is None for t in result.probe.trials)
    assert result.to_json()["pushes"][2]["face"] == "-x"
