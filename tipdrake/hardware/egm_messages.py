"""EGM datagrams <-> plain Python values: the only place that knows the wire units.

Inside tipdrake joints are rad and rad/s; on the EGM wire they are degrees and deg/s
(positions would be mm). Both directions live here: the PC side (decode EgmRobot, encode
EgmSensor) for EgmSession and the robot side (encode EgmRobot, decode EgmSensor) for the
emulator, so both ends of every loopback test share one definition of the conversions.
No sockets here.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

import numpy as np
from google.protobuf.message import DecodeError

from tipdrake.hardware import egm_pb2
from tipdrake.hardware.irb120_limits import NUM_JOINTS

_MEASURED_FORCE_FIELD = 9  # EgmRobot.measuredForce
# States the PC's safety check reads, so a message must carry them. rapidExecState is not
# among them: controllers report it UNDEFINED after restarts (egm.md), so its absence reads
# as UNDEFINED, which counts as running.
_REQUIRED_STATES = ("motorState", "mciState")


class MessageType(enum.IntEnum):
    UNDEFINED = 0
    COMMAND = 1
    DATA = 2
    CORRECTION = 3
    PATH_CORRECTION = 4


class MotorState(enum.IntEnum):
    UNDEFINED = 0
    ON = 1
    OFF = 2


class MciState(enum.IntEnum):
    UNDEFINED = 0
    ERROR = 1
    STOPPED = 2
    RUNNING = 3


class RapidState(enum.IntEnum):
    UNDEFINED = 0
    STOPPED = 1
    RUNNING = 2


class EgmDecodeError(ValueError):
    """A datagram that is not a usable EGM message (corrupt, truncated, missing joints)."""


class WrongMessageType(ValueError):
    """A well-formed EGM message of a type this end does not accept (e.g. an echo)."""


@dataclass(frozen=True)
class MeasuredForce:
    """EgmMeasuredForce in either layout; `fc_active` is None for RW6 (it has no such field)."""

    force: tuple[float, ...]
    fc_active: bool | None


@dataclass(frozen=True)
class RobotFeedback:
    """One EgmRobot message, in SI units."""

    seqno: int
    tm_ms: int
    q: np.ndarray  # feedback joints, rad
    q_planned: np.ndarray | None  # the controller's planned joints, rad
    robot_time_s: float | None  # feedBack.time (sec + usec) when the controller sends it
    motor_state: MotorState
    mci_state: MciState
    rapid_state: RapidState
    mci_convergence_met: bool | None
    measured_force: MeasuredForce | None
    # Required states the message lacks (their fields then read UNDEFINED): a protocol
    # fault, not "motors off", since the robot said nothing about its motors.
    missing_states: tuple[str, ...] = ()

    @property
    def egm_active(self) -> bool:
        """Motors on, MCI running, RAPID running (UNDEFINED counts as running: egm.md)."""
        return (
            not self.missing_states
            and self.motor_state == MotorState.ON
            and self.mci_state == MciState.RUNNING
            and self.rapid_state in (RapidState.RUNNING, RapidState.UNDEFINED)
        )


@dataclass(frozen=True)
class SensorCommand:
    """One EgmSensor message, in SI units (what the robot side receives)."""

    seqno: int
    tm_ms: int
    mtype: MessageType
    q: np.ndarray | None  # planned joints, rad
    qd: np.ndarray | None  # speedRef joints, rad/s


def _deg(values_rad: np.ndarray) -> list[float]:
    return [math.degrees(v) for v in np.asarray(values_rad, dtype=float)]


def _rad(values_deg) -> np.ndarray:
    return np.radians(np.array(values_deg, dtype=float))


def _joints_or_none(container, field: str) -> np.ndarray | None:
    """The 6 joint values of an EgmJoints sub-message, rad; None if absent."""
    if not container.HasField(field):
        return None
    values = getattr(container, field).joints
    if len(values) != NUM_JOINTS:
        raise EgmDecodeError(f"{field}: expected {NUM_JOINTS} joints, got {len(values)}")
    q = _rad(values)
    if not np.all(np.isfinite(q)):
        raise EgmDecodeError(f"{field}: non-finite joint value")
    return q


def _read_varint(data: bytes, pos: int) -> tuple[int, int]:
    value = 0
    for shift in range(0, 64, 7):
        if pos >= len(data):
            raise EgmDecodeError("truncated varint")
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, pos
    raise EgmDecodeError("varint longer than 10 bytes")


def iter_wire_fields(data: bytes):
    """Yield (field_number, wire_type, value) of one message level, without a schema.

    value is an int (varint), 8 bytes (fixed64), the payload bytes (length-delimited) or
    4 bytes (fixed32). Needed where the schema is ambiguous (RW6/RW7 measuredForce) and by
    the wire tests, which check the raw encoding rather than trusting the library.
    """
    pos = 0
    while pos < len(data):
        key, pos = _read_varint(data, pos)
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            value, pos = _read_varint(data, pos)
        elif wire_type == 1:
            value, pos = data[pos : pos + 8], pos + 8
        elif wire_type == 2:
            length, pos = _read_varint(data, pos)
            value, pos = data[pos : pos + length], pos + length
        elif wire_type == 5:
            value, pos = data[pos : pos + 4], pos + 4
        else:
            raise EgmDecodeError(f"unsupported wire type {wire_type} (field {number})")
        if pos > len(data):
            raise EgmDecodeError(f"truncated field {number}")
        yield number, wire_type, value


def _doubles(wire_type: int, value) -> list[float]:
    if wire_type == 1:
        return [struct.unpack("<d", value)[0]]
    if wire_type == 2 and len(value) % 8 == 0:  # packed: tolerated, never sent by the robot
        return list(struct.unpack(f"<{len(value) // 8}d", value))
    raise EgmDecodeError(f"measuredForce: wire type {wire_type} is not a double")


def decode_measured_force(raw: bytes) -> MeasuredForce:
    """Decode an EgmMeasuredForce payload of either RobotWare layout.

    RW6 puts `repeated double force` on field 1 (fixed64 or packed, wire types 1/2); RW7 puts
    `optional bool fcActive` there (varint, wire type 0) and the forces on field 2. The wire
    type of field 1 tells them apart; a message with neither field is RW7 with no data.
    """
    force: list[float] = []
    fc_active: bool | None = None
    rw6 = False
    for number, wire_type, value in iter_wire_fields(raw):
        if number == 1 and wire_type == 0:
            fc_active = bool(value)
        elif number == 1:
            rw6 = True
            force.extend(_doubles(wire_type, value))
        elif number == 2:
            force.extend(_doubles(wire_type, value))
    return MeasuredForce(force=tuple(force), fc_active=None if rw6 else fc_active)


def _measured_force_payload(data: bytes) -> bytes | None:
    payload = None
    for number, wire_type, value in iter_wire_fields(data):
        if number == _MEASURED_FORCE_FIELD and wire_type == 2:
            payload = value  # proto2 semantics: the last occurrence wins
    return payload


def decode_robot_message(data: bytes) -> RobotFeedback:
    """Parse an EgmRobot datagram.

    Raises EgmDecodeError if it does not parse or lacks 6 finite feedback joints, and
    WrongMessageType unless header.mtype is MSGTYPE_DATA (what the controller sends). A
    message that parses but lacks motorState or mciState (a truncated datagram can) is
    returned with `missing_states` naming them, so the receiver can fault on it.
    """
    msg = egm_pb2.EgmRobot()
    try:
        msg.ParseFromString(data)
    except DecodeError as e:
        raise EgmDecodeError(f"not an EgmRobot message: {e}") from e
    if not msg.HasField("header"):
        raise EgmDecodeError("EgmRobot without a header")
    mtype = MessageType(msg.header.mtype)  # a closed proto2 enum: always a known value
    if mtype != MessageType.DATA:
        raise WrongMessageType(f"header.mtype {mtype.name}, expected DATA")
    q = _joints_or_none(msg.feedBack, "joints")
    if q is None:
        raise EgmDecodeError("no feedBack.joints")
    robot_time_s = None
    if msg.feedBack.HasField("time"):
        robot_time_s = msg.feedBack.time.sec + 1e-6 * msg.feedBack.time.usec
    measured_force = None
    if msg.HasField("measuredForce"):
        measured_force = decode_measured_force(_measured_force_payload(data) or b"")
    return RobotFeedback(
        seqno=msg.header.seqno,
        tm_ms=msg.header.tm,
        q=q,
        q_planned=_joints_or_none(msg.planned, "joints"),
        robot_time_s=robot_time_s,
        motor_state=MotorState(msg.motorState.state),
        mci_state=MciState(msg.mciState.state),
        rapid_state=RapidState(msg.rapidExecState.state),
        mci_convergence_met=(msg.mciConvergenceMet if msg.HasField("mciConvergenceMet") else None),
        measured_force=measured_force,
        missing_states=tuple(name for name in _REQUIRED_STATES if not msg.HasField(name)),
    )


def encode_sensor_message(
    seqno: int, tm_ms: int, q: np.ndarray, qd: np.ndarray | None = None
) -> bytes:
    """EgmSensor with planned joints `q` (rad -> deg) and speedRef `qd` (rad/s -> deg/s).

    `qd` defaults to zeros: no velocity feed-forward, the robot's position loop does the work.
    """
    msg = egm_pb2.EgmSensor()
    msg.header.seqno = seqno % (1 << 32)
    msg.header.tm = tm_ms % (1 << 32)
    msg.header.mtype = egm_pb2.EgmHeader.MSGTYPE_CORRECTION
    msg.planned.joints.joints.extend(_deg(q))
    msg.speedRef.joints.joints.extend(_deg(np.zeros(len(q)) if qd is None else qd))
    return msg.SerializeToString()


def encode_robot_message(
    seqno: int,
    tm_ms: int,
    q: np.ndarray,
    q_planned: np.ndarray,
    robot_time_s: float,
    motor_state: MotorState = MotorState.ON,
    mci_state: MciState = MciState.RUNNING,
    rapid_state: RapidState = RapidState.RUNNING,
    mci_convergence_met: bool = False,
    mtype: MessageType = MessageType.DATA,
) -> bytes:
    """EgmRobot as the controller sends it (the emulator's side)."""
    msg = egm_pb2.EgmRobot()
    msg.header.seqno = seqno % (1 << 32)
    msg.header.tm = tm_ms % (1 << 32)
    msg.header.mtype = int(mtype)
    msg.feedBack.joints.joints.extend(_deg(q))
    usec = round(robot_time_s * 1e6)
    msg.feedBack.time.sec, msg.feedBack.time.usec = divmod(usec, 1_000_000)
    msg.planned.joints.joints.extend(_deg(q_planned))
    msg.motorState.state = int(motor_state)
    msg.mciState.state = int(mci_state)
    msg.rapidExecState.state = int(rapid_state)
    msg.mciConvergenceMet = mci_convergence_met
    return msg.SerializeToString()


def decode_sensor_message(data: bytes) -> SensorCommand:
    """Parse an EgmSensor datagram (the emulator's side); raises like decode_robot_message."""
    msg = egm_pb2.EgmSensor()
    try:
        msg.ParseFromString(data)
    except DecodeError as e:
        raise EgmDecodeError(f"not an EgmSensor message: {e}") from e
    if not msg.HasField("header"):
        raise EgmDecodeError("EgmSensor without a header")
    mtype = MessageType(msg.header.mtype)
    if mtype != MessageType.CORRECTION:
        raise WrongMessageType(f"header.mtype {mtype.name}, expected CORRECTION")
    return SensorCommand(
        seqno=msg.header.seqno,
        tm_ms=msg.header.tm,
        mtype=mtype,
        q=_joints_or_none(msg.planned, "joints"),
        qd=_joints_or_none(msg.speedRef, "joints"),
    )
