"""Loopback rig helpers shared by the hardware tests: the hardware scenario on free ports, a
tilt stream publishing a resting object, and the robot, F/T and tilt emulators together."""

import contextlib
import threading
from pathlib import Path

import numpy as np

from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmRobotEmulator
from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig
from tipdrake.hardware.udp_tilt import UdpTiltSender
from tipdrake.objects import models_dir

HARDWARE_YAML = models_dir() / "scenarios" / "hardware.yaml"


# The emulators run as threads of the test's process, so the run's own work (building the
# diagram, the fits) can stall them for longer than the real arm's 0.1 s comm timeout and
# turn a test about something else into a timeout; the tests give the link this much slack.
TEST_COMM_TIMEOUT_S = 1.0


def hardware_yaml(tmp_path: Path, egm: int, netft: int, tilt: int, extra: str = "") -> Path:
    """models/scenarios/hardware.yaml on free ports, with TEST_COMM_TIMEOUT_S as the EGM
    comm timeout and the F/T staleness limit (plus `extra` appended to its hardware
    section, which ends the file)."""
    text = HARDWARE_YAML.read_text()
    for old, new in (
        ("port: 6510 ", f"port: {egm} "),
        ("port: 49152", f"port: {netft}"),
        ("comm_timeout_s: 0.1", f"comm_timeout_s: {TEST_COMM_TIMEOUT_S}"),
        ("ft_stale_s: 0.1", f"ft_stale_s: {TEST_COMM_TIMEOUT_S}"),
    ):
        assert old in text
        text = text.replace(old, new)
    assert "port: 6600" in text
    text = text.replace("port: 6600", f"port: {tilt}")
    path = tmp_path / "hardware.yaml"
    path.write_text(text + "".join(f"  {line}\n" for line in extra.splitlines() if line))
    return path


def tilt_publisher(port: int, stop: threading.Event) -> threading.Thread:
    def run():
        sender = UdpTiltSender("127.0.0.1", port)
        while not stop.wait(1 / 30):
            sender.send(0.0, True)
        sender.close()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@contextlib.contextmanager
def emulated_rig(egm: int, netft: int, tilt: int, q_start):
    """The robot (at q_start, rad), a Net F/T reading zero and a resting tilt stream on the
    given ports, for as long as the block runs; yields the robot emulator."""
    robot = EgmRobotEmulator(EgmEmulatorConfig(port=egm, q0=list(q_start)))
    sensor = NetFtEmulator(NetFtEmulatorConfig(port=netft), lambda t: np.zeros(6))
    stop = threading.Event()
    publisher = tilt_publisher(tilt, stop)
    robot.start()
    sensor.start()
    try:
        yield robot
    finally:
        stop.set()
        publisher.join(2.0)
        sensor.stop()
        robot.stop()
