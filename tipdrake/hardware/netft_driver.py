"""Client for an ATI Net F/T sensor's RDT stream: start (retried), watch, bias, stop.

The start request is a single UDP packet that may be lost, so it is retried until records
arrive. A receive thread keeps only the newest in-order record (rdt_sequence tells lost,
duplicated and reordered datagrams apart), checks the status word, and timestamps it, so a
reader can tell fresh data from stale. Only one client owns the stream: stop() sends the
stop command so the next client can start. Sockets and threads, no Drake.
"""

import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from tipdrake.hardware.netft_protocol import (
    RDT_PORT,
    NetFtCalibration,
    RdtCommand,
    RdtFormatError,
    decode_records,
    encode_request,
)
from tipdrake.hardware.sequence import SequenceCounts, SequenceTracker

_MAX_DATAGRAM = 65535


class NetFtTimeoutError(TimeoutError):
    """The sensor did not start streaming."""


@dataclass
class NetFtConfig:
    address: str = "127.0.0.1"  # the sensor's IP (ATI's factory default is 192.168.1.1)
    port: int = RDT_PORT
    calibration: NetFtCalibration = field(default_factory=NetFtCalibration)
    start_attempts: int = 5
    start_retry_s: float = 0.2  # wait this long for a record before resending start
    stale_after_s: float = 0.05  # no fresh healthy record for this long -> stale


@dataclass(frozen=True)
class NetFtReading:
    wrench: np.ndarray  # [tx, ty, tz, fx, fy, fz], N m and N, sensor frame, not tared
    rdt_sequence: int
    ft_sequence: int
    status: int
    received_at: float  # time.monotonic()


@dataclass
class NetFtCounters:
    datagrams: int = 0
    malformed: int = 0
    foreign: int = 0  # from another address than the sensor's
    unhealthy: int = 0  # records with a non-zero status


class NetFtDriver:
    def __init__(self, config: NetFtConfig | None = None):
        self.config = config or NetFtConfig()
        self.config.calibration.validate()
        try:
            self._sensor_ip = socket.gethostbyname(self.config.address)
        except OSError as e:  # the resolver's message names neither the field nor the host
            raise OSError(
                f"Net F/T address {self.config.address!r}: cannot resolve this host "
                f"({e.strerror or e})"
            ) from None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("", 0))
        self._sock.settimeout(0.01)
        self._lock = threading.Lock()
        self._first = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._latest: NetFtReading | None = None
        self._last_status = 0
        self._sequence = SequenceTracker()
        self.counters = NetFtCounters()

    def _send(self, command: RdtCommand) -> None:
        self._sock.sendto(encode_request(command), (self._sensor_ip, self.config.port))

    def start(self) -> NetFtReading:
        """Start real-time streaming and return the newest reading once records flow;
        NetFtTimeoutError if the sensor stays silent after `start_attempts` requests."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="netft", daemon=True)
            self._thread.start()
        for _ in range(self.config.start_attempts):
            self._send(RdtCommand.START_REALTIME)
            if self._first.wait(self.config.start_retry_s):
                return self.latest()
        where = f"Net F/T at {self.config.address}:{self.config.port}"
        attempts = f"{self.config.start_attempts} start requests"
        with self._lock:
            unhealthy, status = self.counters.unhealthy, self._last_status
        if unhealthy:  # it streams, but flags every record: a sensor fault, not the link
            raise NetFtTimeoutError(
                f"{where} sent only records with a non-zero status (status 0x{status:08x}, "
                f"{unhealthy} records) after {attempts}: check the sensor's error state"
            )
        raise NetFtTimeoutError(
            f"{where} sent no record after {attempts} (address, power, another client?)"
        )

    def bias(self) -> None:
        """Ask the sensor to zero itself on the current load (software bias)."""
        self._send(RdtCommand.SET_SOFTWARE_BIAS)

    def stop(self) -> None:
        """Send stop (the stream has one owner) and end the receive thread."""
        try:
            self._send(RdtCommand.STOP)
        except OSError:
            pass  # network already gone: nothing more to release
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        self._sock.close()

    def latest(self) -> NetFtReading | None:
        with self._lock:
            return self._latest

    def is_stale(self, now: float | None = None) -> bool:
        """True without a fresh, healthy record in the last `stale_after_s`."""
        now = time.monotonic() if now is None else now
        with self._lock:
            if self._latest is None or self._last_status != 0:
                return True
            return now - self._latest.received_at > self.config.stale_after_s

    @property
    def last_status(self) -> int:
        """Status word of the newest in-order record (0 = healthy)."""
        with self._lock:
            return self._last_status

    def sequence_counts(self) -> SequenceCounts:
        with self._lock:
            return SequenceCounts(**vars(self._sequence.counts))

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, (ip, _) = self._sock.recvfrom(_MAX_DATAGRAM)
            except (TimeoutError, BlockingIOError, InterruptedError):
                continue
            except OSError:
                if self._stop.is_set():
                    break
                continue  # e.g. ICMP unreachable while the sensor boots
            self._handle(data, ip, time.monotonic())

    def _handle(self, data: bytes, ip: str, received_at: float) -> None:
        with self._lock:
            self.counters.datagrams += 1
            if ip != self._sensor_ip:
                self.counters.foreign += 1
                return
            try:
                records = decode_records(data)
            except RdtFormatError:
                self.counters.malformed += 1
                return
            for record in records:
                if not SequenceTracker.is_fresh(self._sequence.classify(record.rdt_sequence)):
                    continue
                self._last_status = record.status
                if record.status != 0:
                    self.counters.unhealthy += 1
                    continue  # keep the last healthy wrench; is_stale() reports it
                self._latest = NetFtReading(
                    wrench=self.config.calibration.wrench_from_counts(np.array(record.counts)),
                    rdt_sequence=record.rdt_sequence,
                    ft_sequence=record.ft_sequence,
                    status=record.status,
                    received_at=received_at,
                )
                self._first.set()
