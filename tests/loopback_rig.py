"""Loopback rig helpers shared by the hardware tests: free UDP ports, the hardware scenario
on them, and a tilt stream publishing a resting object."""

import socket
import threading
from pathlib import Path

from tipdrake.hardware.udp_tilt import UdpTiltSender
from tipdrake.objects import models_dir

HARDWARE_YAML = models_dir() / "scenarios" / "hardware.yaml"


def free_udp_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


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
