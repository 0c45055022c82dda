"""A Net F/T emulator: an RDT server that streams records from a wrench callback.

It answers start / stop / bias requests on a UDP port as the sensor does, and streams one
36-byte record per sample to whoever sent the start, at `rate_hz`. The wrench comes from a
callback of the time since the emulator started (a constant by default; a Drake plant's
reaction wrench in a full dry run). Loss and a non-zero status word can be injected.
"""

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tipdrake.hardware.netft_protocol import (
    NetFtCalibration,
    RdtCommand,
    RdtFormatError,
    RdtRecord,
    decode_request,
    encode_record,
)
from tipdrake.hardware.socket_loop import SocketLoop

WrenchSource = Callable[[float], np.ndarray]  # t (s) -> [tx, ty, tz, fx, fy, fz], SI


@dataclass
class NetFtEmulatorConfig:
    address: str = "127.0.0.1"
    port: int = 49152  # 0 picks a free port (tests)
    rate_hz: float = 500.0
    calibration: NetFtCalibration = field(default_factory=NetFtCalibration)
    loss: float = 0.0  # probability a record is not sent (its rdt_sequence is skipped)
    status: int = 0  # status word put in every record
    seed: int = 0


class NetFtEmulator(SocketLoop):
    thread_name = "netft-emulator"

    def __init__(
        self, config: NetFtEmulatorConfig | None = None, wrench_source: WrenchSource | None = None
    ):
        self.config = config or NetFtEmulatorConfig()
        self.wrench_source = wrench_source or (lambda t: np.zeros(6))
        self._rng = np.random.default_rng(self.config.seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((self.config.address, self.config.port))
        self._sock.settimeout(0.0)
        self._client: tuple[str, int] | None = None
        self._remaining: int | None = None  # samples left; None = forever
        self._bias = np.zeros(6)
        self._rdt_sequence = 0
        self._ft_sequence = 0
        self.records_sent = 0
        self.requests = {command: 0 for command in RdtCommand}
        self._init_loop()
        self._t0 = time.monotonic()

    @property
    def streaming(self) -> bool:
        return self._client is not None

    def _run(self) -> None:
        period = 1.0 / self.config.rate_hz
        next_sample = time.monotonic()
        while not self._stop.is_set():
            self._handle_requests()
            now = time.monotonic()
            if now >= next_sample:
                self._ft_sequence += 1  # the device samples whether or not anyone listens
                if self._client is not None:
                    self._send_record(now - self._t0)
                next_sample += period
                if next_sample < now:
                    next_sample = now + period
            time.sleep(max(0.0, min(next_sample - time.monotonic(), 0.001)))

    def _raw_wrench(self, t: float) -> np.ndarray:
        return np.asarray(self.wrench_source(t), dtype=float)

    def _handle_requests(self) -> None:
        while True:
            try:
                data, sender = self._sock.recvfrom(64)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            try:
                command, sample_count = decode_request(data)
            except RdtFormatError:
                continue
            self.requests[command] += 1
            if command in (RdtCommand.START_REALTIME, RdtCommand.START_BUFFERED):
                self._client = sender
                self._remaining = sample_count or None
            elif command == RdtCommand.STOP:
                self._client = None
            elif command == RdtCommand.SET_SOFTWARE_BIAS:
                self._bias = self._raw_wrench(time.monotonic() - self._t0)

    def _send_record(self, t: float) -> None:
        client = self._client
        self._rdt_sequence += 1
        if self._remaining is not None:
            self._remaining -= 1
            if self._remaining <= 0:  # this is the last requested sample
                self._client, self._remaining = None, None
        if self._rng.random() < self.config.loss:
            return
        counts = self.config.calibration.counts_from_wrench(self._raw_wrench(t) - self._bias)
        record = RdtRecord(
            self._rdt_sequence, self._ft_sequence, self.config.status, tuple(int(c) for c in counts)
        )
        try:
            self._sock.sendto(encode_record(record), client)
            self.records_sent += 1
        except OSError:
            pass  # the client went away
