"""`tipdrake run` on loopback: the tilt stream, the pre-motion check, and a full trial.

The full trial runs the Drake-plant rig in its own process (`egm-sim --plant drake` with
the Net F/T emulator and the tilt stream), and `tipdrake run` in this one, both at an
eighth of real time (rig --time-scale and scenario time_scale RIG_TIME_SCALE): this 2-core
machine, shared with the suite's other worker, cannot simulate the plant and run the PC
diagram both in real time (at half speed, beside a loaded second worker, the finger lost
the contact and the trial saw 0.1 N; at a quarter, beside a campaign, it failed once). The physics
is in plant time, so the estimate is comparable with a pure-simulation run_trial of the same
scenario. Controller "mpc" and eta 0.5 keep the trial short (about 10 s of plant time).
"""

import json
import math
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from loopback_rig import emulated_rig, hardware_yaml, tilt_publisher
from pydrake.common.yaml import yaml_dump_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tipdrake.cli import main
from tipdrake.closed_loop import trial_meta
from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmFaultInjection, EgmRobotEmulator
from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig
from tipdrake.hardware.run import LoadHardwareScenario
from tipdrake.hardware.socket_loop import free_udp_ports
from tipdrake.hardware.udp_tilt import (
    DATAGRAM_SIZE,
    TiltDecodeError,
    TiltFrame,
    UdpTiltReceiver,
    UdpTiltSender,
    UdpTiltSource,
    decode_tilt,
    encode_tilt,
)
from tipdrake.objects import models_dir
from tipdrake.station import GetTippingSetup, GetToolMass, LoadScenario, ResolveScenario, Scenario

REPO = Path(__file__).resolve().parents[1]


RIG_TIME_SCALE = 0.125  # plant time per wall second for the full trial (module docstring)


# -- the tilt stream ----------------------------------------------------------------------------


def test_tilt_datagram_round_trip_and_malformed_ones_are_refused():
    frame = TiltFrame(seq=7, theta=math.radians(3.5), visible=True, age_s=0.0123, sender_time=2.5)
    data = encode_tilt(frame)
    assert len(data) == DATAGRAM_SIZE == 32
    assert data[:4] == b"TILT" and data[4] == 1 and data[5] == 1
    back = decode_tilt(data)
    assert back.seq == 7 and back.visible and back.theta == frame.theta
    assert back.age_s == pytest.approx(0.0123, abs=1e-6) and back.sender_time == 2.5
    hidden = decode_tilt(encode_tilt(TiltFrame(seq=2**32 + 1, theta=math.nan, visible=False)))
    assert hidden.seq == 1 and not hidden.visible and hidden.theta == 0.0
    with pytest.raises(ValueError):
        encode_tilt(TiltFrame(seq=0, theta=math.inf, visible=True))
    for bad in (data[:31], b"TILX" + data[4:], data[:4] + b"\x02" + data[5:], b""):
        with pytest.raises(TiltDecodeError):
            decode_tilt(bad)


def test_udp_tilt_source_outputs_theta_visibility_and_age_on_loopback():
    receiver = UdpTiltReceiver("127.0.0.1", 0)
    sender = UdpTiltSender(*receiver.local_address)
    try:
        builder = DiagramBuilder()
        source = builder.AddSystem(UdpTiltSource(receiver, period_s=0.004))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        source_context = source.GetMyContextFromRoot(context)
        simulator.Initialize()

        def out(name: str) -> float:
            return source.GetOutputPort(name).Eval(source_context)[0]

        assert out("theta") == 0.0 and out("tag_visible") == 0.0 and out("tilt_age") == np.inf
        sender.send(0.02, True, age_s=0.01)
        assert receiver.wait_for_frame(2.0) is not None
        simulator.AdvanceTo(0.008)
        assert out("theta") == pytest.approx(0.02) and out("tag_visible") == 1.0
        age = out("tilt_age")
        assert 0.01 <= age < 1.0  # the sender's 10 ms plus this process's delay
        simulator.AdvanceTo(0.108)
        assert out("tilt_age") == pytest.approx(age + 0.1, abs=1e-9)  # grows with time
        receiver._handle(b"garbage", time.monotonic())  # counted, ignored
        sender.send(float("nan"), False)  # tag not seen: theta held, flagged
        deadline = time.monotonic() + 2.0
        while receiver.counts().sequence.received < 2 and time.monotonic() < deadline:
            time.sleep(0.002)
        simulator.AdvanceTo(0.116)
        assert out("theta") == pytest.approx(0.02) and out("tag_visible") == 0.0
        assert out("tilt_age") > age + 0.1
        counts = receiver.counts()
        assert counts.malformed == 1 and counts.sequence.received == 2
    finally:
        sender.close()
        receiver.close()


# -- the pre-motion check --------------------------------------------------------------------


def test_dry_run_with_nothing_listening_refuses_with_one_line(tmp_path, capsys):
    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    text = path.read_text().replace("first_message_timeout_s: 5.0", "first_message_timeout_s: 1.0")
    path.write_text(text)
    start = time.monotonic()
    code = main(["run", "--scenario", str(path), "--dry-run", "--json"])
    assert time.monotonic() - start < 10.0
    assert code == 1
    result = json.loads(capsys.readouterr().out)
    assert result["status"] == "refused" and result["dry_run"] is True
    assert f"127.0.0.1:{egm}" in result["reason"] and "\n" not in result["reason"]
    assert "EGM" in result["reason"]


def test_a_rig_spelled_with_model_drivers_passes_the_same_dry_run(tmp_path, capsys):
    egm, netft, tilt = free_udp_ports(3)
    named = LoadHardwareScenario(str(hardware_yaml(tmp_path, egm, netft, tilt)))
    spelled = tmp_path / "drivers.yaml"
    spelled.write_text(
        "object: box\n"
        f"object_pose: {{x: {named.object_pose.x}, y: 0.0, yaw: 0.0}}\n"
        f"q0: {list(named.q0)}\n"
        "model_drivers:\n"
        "  irb120: !EgmDriver\n"
        f"    session: {{port: {egm}, comm_timeout_s: {named.hardware.egm.comm_timeout_s}}}\n"
        "  tool: !NetFtSensorDriver\n"
        f"    sensor: {{port: {netft}}}\n"
        "hardware:\n"
        f"  tilt: !UdpTiltConfig {{port: {tilt}}}\n"
        f"  ft_stale_s: {named.hardware.ft_stale_s}\n"
    )
    loaded = LoadHardwareScenario(str(spelled))
    assert (loaded.hardware.egm.port, loaded.hardware.netft.port) == (egm, netft)
    with emulated_rig(egm, netft, tilt, np.asarray(named.q0)):
        code = main(["run", "--scenario", str(spelled), "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "status: OK" in out and "motors ON" in out


@pytest.mark.parametrize("offset_deg", [0.0, 2.0])
def test_dry_run_checks_joints_against_q0_and_never_moves_the_arm(tmp_path, capsys, offset_deg):
    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    q0 = np.asarray(LoadHardwareScenario(str(path)).q0)
    q_start = q0 + np.radians([offset_deg, 0, 0, 0, 0, 0])
    with emulated_rig(egm, netft, tilt, q_start) as robot:
        code = main(["run", "--scenario", str(path), "--dry-run"])
    out = capsys.readouterr().out
    np.testing.assert_allclose(robot.position(), q_start, atol=1e-12)  # no motion either way
    if offset_deg == 0.0:
        assert code == 0, out
        assert "status: OK" in out and "motors ON" in out and "theta +0.00 deg" in out
    else:
        assert code == 1
        assert "joint 1 is 2.00 deg from the scenario's q0 (limit 1.00 deg)" in out


def test_bad_input_names_the_field_and_leaves_no_output_directory(tmp_path, capsys):
    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    text = path.read_text()
    assert "address: 127.0.0.1        # the sensor" in text
    path.write_text(text.replace("127.0.0.1        # the sensor", "no.such.invalid  # the sensor"))
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "hardware.netft.address 'no.such.invalid': cannot resolve" in err
    assert not out.exists()
    path.write_text(text.replace("max_step_rad: 0.004", "max_step_rad: 0.004\n    cycle_s: 0"))
    assert main(["run", "--scenario", str(path), "--out", str(out)]) == 2
    assert "hardware.egm.cycle_s must be > 0, got 0.0" in capsys.readouterr().err
    assert not out.exists()
    path.write_text(text + "  tool_mass: -0.3\n")
    assert main(["run", "--scenario", str(path), "--out", str(out)]) == 2
    assert "tool_mass -0.3: must be a positive mass (kg)" in capsys.readouterr().err
    assert not out.exists()


def test_a_refused_check_leaves_no_output_directory(tmp_path, capsys):
    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    text = path.read_text().replace("first_message_timeout_s: 5.0", "first_message_timeout_s: 0.2")
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["run", "--scenario", str(path), "--out", str(out)]) == 1
    assert "no message from the robot" in capsys.readouterr().out
    assert not out.exists()


def test_a_fault_mid_run_is_printed_with_its_reason_and_recorded_in_the_trial(tmp_path, capsys):
    """The robot goes silent once the run has started (its output directory appears just
    before the first motion): the run stops on the comm timeout, says why, and the trial's
    sidecar records the fault."""
    from tipdrake.trial import read_meta

    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    q0 = np.asarray(LoadHardwareScenario(str(path)).q0)
    faults = EgmFaultInjection()
    robot = EgmRobotEmulator(EgmEmulatorConfig(port=egm, q0=q0.tolist(), faults=faults))
    sensor = NetFtEmulator(NetFtEmulatorConfig(port=netft), lambda t: np.zeros(6))
    stop = threading.Event()
    publisher = tilt_publisher(tilt, stop)
    out = tmp_path / "out"

    def silence_after_start() -> None:
        if _wait(out.exists, 60.0):
            replies = len(robot.received_commands)
            _wait(lambda: len(robot.received_commands) > replies + 50, 10.0)
        faults.stop_sending_after_s = 0.0  # from the next cycle on: silent

    injector = threading.Thread(target=silence_after_start, daemon=True)
    robot.start()
    sensor.start()
    injector.start()
    try:
        code = main(["run", "--scenario", str(path), "--out", str(out)])
    finally:
        injector.join(70.0)
        stop.set()
        publisher.join(2.0)
        sensor.stop()
        robot.stop()
    printed = capsys.readouterr().out
    assert code == 1, printed
    reason = re.search(r"status: REFUSED — (.*)", printed).group(1)
    assert re.fullmatch(
        r"EGM fault comm_timeout: no robot message for \d+ ms \(limit 1000 ms\)", reason
    )
    sidecar = json.loads((out / "trial.json").read_text())
    assert sidecar["fault"] == {"code": "egm_comm_timeout", "message": reason}
    assert read_meta(out / "trial.json").extra["fault"] == sidecar["fault"]  # a reader keeps it
    commands = np.array([q for _, q in robot.received_commands])
    assert np.abs(np.diff(commands, axis=0)).max() <= 0.004 + 1e-12  # the step limit held


def _wait(predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.005)
    return predicate()


# -- the full trial ------------------------------------------------------------------------------


def _start_rig(scenario_yaml: Path, egm: int, netft: int, tilt: int) -> subprocess.Popen:
    command = [
        sys.executable,
        "-m",
        "tipdrake.cli",
        "egm-sim",
        "--plant",
        "drake",
        "--scenario",
        str(scenario_yaml),
        "--port",
        str(egm),
        "--netft-port",
        str(netft),
        "--tilt-port",
        str(tilt),
        "--time-scale",
        str(RIG_TIME_SCALE),
        "--duration",
        "180",
        "--status-every",
        "5",
    ]
    return subprocess.Popen(
        command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout_s: float) -> list[str]:
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    seen, deadline = [], time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            assert proc.poll() is None, "egm-sim exited:\n" + "".join(seen)
            continue
        seen.append(line)
        if needle in line:
            return seen
    raise AssertionError(f"egm-sim did not print {needle!r} in {timeout_s} s:\n" + "".join(seen))


def test_full_trial_through_tipdrake_run_matches_the_pure_simulation(tmp_path, capsys):
    from tipdrake.closed_loop import TrialConfig
    from tipdrake.experiments import run_trial

    egm, netft, tilt = free_udp_ports(3)
    path = hardware_yaml(tmp_path, egm, netft, tilt)
    path.write_text(path.read_text().replace("time_scale: 1.0", f"time_scale: {RIG_TIME_SCALE}"))
    hw = LoadHardwareScenario(str(path))
    box = LoadScenario(str(models_dir() / "scenarios" / "box.yaml"))
    assert (hw.object, hw.object_pose, hw.q0) == (
        box.object,
        box.object_pose,
        box.q0,
    )
    scenario_yaml = tmp_path / "rig_scenario.yaml"
    scenario_yaml.write_text(yaml_dump_typed(hw, schema=Scenario))

    rig = _start_rig(scenario_yaml, egm, netft, tilt)
    try:
        _wait_for_line(rig, "egm-sim: tilt ->", 60.0)
        code = main(
            [
                "run",
                "--scenario",
                str(path),
                "--eta",
                "0.5",
                "--controller",
                "mpc",
                "--json",
                "--out",
                str(tmp_path / "out"),
            ]
        )
    finally:
        rig.terminate()
        rig.wait(10.0)
    result = json.loads(capsys.readouterr().out)
    assert code == 0, result
    assert result["status"] == "ok" and result["phase"] == "hold" and not result["dry_run"]
    assert "truth" not in result and "rel_error" not in result
    sidecar = json.loads((tmp_path / "out" / "trial.json").read_text())
    assert "truth" not in sidecar and sidecar["eta"] == 0.5
    assert (tmp_path / "out" / "trial.csv").is_file() and (tmp_path / "out" / "fit.png").is_file()
    assert (
        result["link"]["egm"]["refused_targets"] == 0 and result["link"]["tilt"]["received"] > 100
    )
    # One F/T record per logged sample (the run is paced per sample period): paced per EGM
    # period, 27 % of the rows were repeats and z_c came out +1.7 % from the pure sim.
    netft = result["link"]["netft"]
    assert netft["repeated_samples"] < 0.1 * netft["samples"], result["link"]

    pure, _, _ = run_trial(TrialConfig(scenario=hw, eta=0.5, controller="mpc", seed=0))
    assert pure.status == "ok"
    expected = pure.offline.combined
    got = result["combined"]
    d_mass, d_z_c = got["mass"] / expected.mass - 1, got["z_c"] / expected.z_c - 1
    print(
        f"hardware path mass {got['mass']:.5f} z_c {got['z_c']:.5f}, pure sim mass "
        f"{expected.mass:.5f} z_c {expected.z_c:.5f}: {100 * d_mass:+.2f} % / "
        f"{100 * d_z_c:+.2f} %, link {result['link']}"
    )
    # The two runs' noise realisations differ (the rig draws its own per record), which
    # alone spreads z_c by about 0.5 % (SD); a PC loop that runs late (a loaded machine:
    # the suite's other worker and the rig on two cores) adds a bias of up to 2 %
    # (docs/performance.md gives the unloaded spread), hence 3 %.
    assert got["mass"] == pytest.approx(expected.mass, rel=0.03)
    assert got["z_c"] == pytest.approx(expected.z_c, rel=0.03)


def test_the_rig_declares_its_own_tool_mass(tmp_path):
    """The sidecar's tool_mass is the rig's when its scenario states one, else the model's."""
    egm, netft, tilt = free_udp_ports(3)
    for extra, expected in (("", GetToolMass()), ("tool_mass: 0.35", 0.35)):
        hw = LoadHardwareScenario(str(hardware_yaml(tmp_path, egm, netft, tilt, extra)))
        setup = GetTippingSetup(ResolveScenario(hw))
        meta = trial_meta(setup, hw.hardware.eta, None, hw.hardware.tool_mass)
        assert meta.tool_mass == pytest.approx(expected) and meta.truth is None
