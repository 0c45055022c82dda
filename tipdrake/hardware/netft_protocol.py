"""ATI Net F/T RDT (raw data transfer over UDP) encoding, from shared/reference/netft.md.

Requests are 8 bytes (uint16 0x1234, uint16 command, uint32 sample count); records are 36
bytes (uint32 rdt_sequence, ft_sequence, status, then int32 Fx Fy Fz Tx Ty Tz in counts),
all big-endian. Counts become SI through a calibration: counts per unit, and the unit itself
(the sensor may be configured for N mm, lbf, ...). Tipdrake's wrench order is Drake's:
torque first, then force. Pure: no sockets.
"""

import enum
import struct
from dataclasses import dataclass

import numpy as np

RDT_PORT = 49152
REQUEST_HEADER = 0x1234
RECORD_SIZE = 36
_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")
_POSITIVE_CALIBRATION_FIELDS = (
    "counts_per_force",
    "counts_per_torque",
    "force_unit_in_newton",
    "torque_unit_in_newton_metre",
)


class RdtCommand(enum.IntEnum):
    STOP = 0x0000
    START_REALTIME = 0x0002
    START_BUFFERED = 0x0003
    START_MULTI_UNIT = 0x0004
    RESET_THRESHOLD_LATCH = 0x0041
    SET_SOFTWARE_BIAS = 0x0042


class RdtFormatError(ValueError):
    """A datagram that is not a whole number of 36-byte records (or not a request)."""


@dataclass
class NetFtCalibration:
    """How to turn counts into SI. ATI's usual 1e6 counts per unit is not guaranteed: take
    the values from the sensor's configuration page (cfgcpf / cfgcpt) and its units.
    (Mutable, so pydrake's yaml loader can fill it; `validate()` before use.)"""

    counts_per_force: float = 1_000_000.0
    counts_per_torque: float = 1_000_000.0
    force_unit_in_newton: float = 1.0  # 4.4482216 for lbf
    torque_unit_in_newton_metre: float = 1.0  # 0.001 for N mm

    def validate(self) -> None:
        for name in _POSITIVE_CALIBRATION_FIELDS:
            if not getattr(self, name) > 0:
                raise ValueError(f"NetFtCalibration.{name} must be > 0, got {getattr(self, name)}")

    def wrench_from_counts(self, counts: np.ndarray) -> np.ndarray:
        """[Fx, Fy, Fz, Tx, Ty, Tz] counts -> [tx, ty, tz, fx, fy, fz] in N m and N."""
        counts = np.asarray(counts, dtype=float)
        force = counts[:3] / self.counts_per_force * self.force_unit_in_newton
        torque = counts[3:] / self.counts_per_torque * self.torque_unit_in_newton_metre
        return np.concatenate([torque, force])

    def counts_from_wrench(self, wrench: np.ndarray) -> np.ndarray:
        """The inverse (the emulator's side), rounded to int32 counts."""
        wrench = np.asarray(wrench, dtype=float)
        force = wrench[3:] / self.force_unit_in_newton * self.counts_per_force
        torque = wrench[:3] / self.torque_unit_in_newton_metre * self.counts_per_torque
        counts = np.rint(np.concatenate([force, torque]))
        return np.clip(counts, -(2**31), 2**31 - 1).astype(np.int64)


@dataclass(frozen=True)
class RdtRecord:
    rdt_sequence: int
    ft_sequence: int
    status: int  # 0 = healthy
    counts: tuple[int, int, int, int, int, int]  # Fx, Fy, Fz, Tx, Ty, Tz


def encode_request(command: RdtCommand, sample_count: int = 0) -> bytes:
    """An RDT request; sample_count 0 streams until stopped."""
    return _REQUEST.pack(REQUEST_HEADER, int(command), sample_count)


def decode_request(data: bytes) -> tuple[RdtCommand, int]:
    """The sensor's side (emulator): (command, sample_count)."""
    if len(data) != _REQUEST.size:
        raise RdtFormatError(f"RDT request of {len(data)} bytes, expected {_REQUEST.size}")
    header, command, sample_count = _REQUEST.unpack(data)
    if header != REQUEST_HEADER:
        raise RdtFormatError(f"RDT request header 0x{header:04x}, expected 0x1234")
    try:
        return RdtCommand(command), sample_count
    except ValueError as e:
        raise RdtFormatError(f"unknown RDT command 0x{command:04x}") from e


def encode_record(record: RdtRecord) -> bytes:
    return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status, *record.counts)


def decode_records(data: bytes) -> list[RdtRecord]:
    """All records in one datagram (one in real-time mode, several in buffered mode)."""
    if not data or len(data) % RECORD_SIZE:
        raise RdtFormatError(f"RDT datagram of {len(data)} bytes is not a multiple of 36")
    records = []
    for offset in range(0, len(data), RECORD_SIZE):
        rdt, ft, status, *counts = _RECORD.unpack_from(data, offset)
        records.append(RdtRecord(rdt, ft, status, tuple(counts)))
    return records
