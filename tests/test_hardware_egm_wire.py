"""EGM messages on the wire, checked byte by byte against egm.md (not through the library)."""

import math
import struct

import numpy as np
import pytest

from tipdrake.hardware import egm_pb2
from tipdrake.hardware.egm_messages import (
    EgmDecodeError,
    MciState,
    MessageType,
    MotorState,
    RapidState,
    WrongMessageType,
    decode_measured_force,
    decode_robot_message,
    decode_sensor_message,
    encode_robot_message,
    encode_sensor_message,
    iter_wire_fields,
)
from tipdrake.hardware.sequence import Arrival, SequenceTracker

Q = np.array([0.1, -0.2, 0.3, -0.4, 0.5, -0.6])  # rad
QD = np.array([0.01, 0.02, 0.03, 0.04, 0.05, 0.06])  # rad/s


def fields(data: bytes) -> dict[int, list[tuple[int, object]]]:
    out: dict[int, list[tuple[int, object]]] = {}
    for number, wire_type, value in iter_wire_fields(data):
        out.setdefault(number, []).append((wire_type, value))
    return out


def unpacked_doubles(entries) -> list[float]:
    assert all(wire_type == 1 for wire_type, _ in entries), "doubles must be unpacked (fixed64)"
    return [struct.unpack("<d", value)[0] for _, value in entries]


def test_sensor_message_fields_numbers_and_degrees():
    top = fields(encode_sensor_message(seqno=7, tm_ms=1234, q=Q, qd=QD))
    assert set(top) == {1, 2, 3}  # header, planned, speedRef
    header = fields(top[1][0][1])
    assert header == {1: [(0, 7)], 2: [(0, 1234)], 3: [(0, 3)]}  # mtype CORRECTION = 3
    planned = fields(top[2][0][1])
    assert set(planned) == {1}  # planned.joints only
    joints = fields(planned[1][0][1])
    assert set(joints) == {1}
    np.testing.assert_allclose(unpacked_doubles(joints[1]), np.degrees(Q), rtol=0, atol=1e-12)
    speed = fields(fields(top[3][0][1])[1][0][1])  # speedRef.joints.joints
    np.testing.assert_allclose(unpacked_doubles(speed[1]), np.degrees(QD), rtol=0, atol=1e-12)


def test_sensor_message_default_speed_is_zero():
    command = decode_sensor_message(encode_sensor_message(1, 0, Q))
    np.testing.assert_array_equal(command.qd, np.zeros(6))
    np.testing.assert_allclose(command.q, Q, atol=1e-15)
    assert command.mtype == MessageType.CORRECTION


def test_robot_message_fields_numbers_and_units():
    data = encode_robot_message(
        seqno=42, tm_ms=168, q=Q, q_planned=Q + 0.01, robot_time_s=12.345678,
        motor_state=MotorState.ON, mci_state=MciState.RUNNING, rapid_state=RapidState.RUNNING,
    )  # fmt: skip
    top = fields(data)
    assert fields(top[1][0][1]) == {1: [(0, 42)], 2: [(0, 168)], 3: [(0, 2)]}  # DATA = 2
    feedback = fields(top[2][0][1])
    np.testing.assert_allclose(
        unpacked_doubles(fields(feedback[1][0][1])[1]), np.degrees(Q), atol=1e-12
    )
    assert fields(feedback[4][0][1]) == {1: [(0, 12)], 2: [(0, 345678)]}  # EgmClock sec, usec
    planned = fields(fields(top[3][0][1])[1][0][1])
    np.testing.assert_allclose(unpacked_doubles(planned[1]), np.degrees(Q + 0.01), atol=1e-12)
    assert fields(top[4][0][1]) == {1: [(0, 1)]}  # motorState MOTORS_ON
    assert fields(top[5][0][1]) == {1: [(0, 3)]}  # mciState MCI_RUNNING
    assert top[6] == [(0, 0)]  # mciConvergenceMet false
    assert fields(top[8][0][1]) == {1: [(0, 2)]}  # rapidExecState RAPID_RUNNING


def test_robot_message_round_trip_in_si():
    data = encode_robot_message(5, 20, Q, Q + 0.01, 0.02, motor_state=MotorState.OFF)
    feedback = decode_robot_message(data)
    assert (feedback.seqno, feedback.tm_ms) == (5, 20)
    np.testing.assert_allclose(feedback.q, Q, atol=1e-15)
    np.testing.assert_allclose(feedback.q_planned, Q + 0.01, atol=1e-15)
    assert feedback.robot_time_s == pytest.approx(0.02)
    assert feedback.motor_state == MotorState.OFF
    assert not feedback.egm_active
    assert feedback.measured_force is None


def test_undefined_rapid_state_counts_as_running():
    data = encode_robot_message(1, 0, Q, Q, 0.0, rapid_state=RapidState.UNDEFINED)
    assert decode_robot_message(data).egm_active
    data = encode_robot_message(1, 0, Q, Q, 0.0, rapid_state=RapidState.STOPPED)
    assert not decode_robot_message(data).egm_active


def test_robot_message_without_motor_or_mci_state_names_them_and_is_not_active():
    full = encode_robot_message(1, 0, Q, Q, 0.0)
    assert decode_robot_message(full).missing_states == ()
    msg = egm_pb2.EgmRobot.FromString(full)
    msg.ClearField("motorState")
    feedback = decode_robot_message(msg.SerializeToString())
    assert feedback.missing_states == ("motorState",) and not feedback.egm_active
    msg.ClearField("mciState")
    msg.ClearField("rapidExecState")  # may be absent (read as UNDEFINED, running)
    assert decode_robot_message(msg.SerializeToString()).missing_states == (
        "motorState",
        "mciState",
    )


def _rw7_robot_with_force() -> bytes:
    msg = egm_pb2.EgmRobot.FromString(encode_robot_message(1, 0, Q, Q, 0.0))
    msg.measuredForce.fcActive = True
    msg.measuredForce.force.extend([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    return msg.SerializeToString()


def test_measured_force_rw7_layout():
    force = decode_robot_message(_rw7_robot_with_force()).measured_force
    assert force.fc_active is True
    assert force.force == (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)


def test_measured_force_rw6_layout_decided_by_wire_type():
    values = [4.0, -5.0, 6.0, 0.4, -0.5, 0.6]
    rw6_payload = b"".join(b"\x09" + struct.pack("<d", v) for v in values)  # field 1, fixed64
    assert decode_measured_force(rw6_payload).force == tuple(values)
    assert decode_measured_force(rw6_payload).fc_active is None
    robot = encode_robot_message(1, 0, Q, Q, 0.0)
    robot += b"\x4a" + bytes([len(rw6_payload)]) + rw6_payload  # field 9, length-delimited
    force = decode_robot_message(robot).measured_force
    assert force.force == tuple(values) and force.fc_active is None


@pytest.mark.parametrize(
    "data",
    [b"\xff\xff\xff", b"\x0a\x05\x08", bytes(range(256)), b""],
    ids=["garbage", "truncated", "bytes", "empty"],
)
def test_malformed_robot_datagrams_raise_decode_error(data):
    with pytest.raises((EgmDecodeError, WrongMessageType)):
        decode_robot_message(data)


def test_wrong_type_and_missing_joints():
    with pytest.raises(WrongMessageType):
        decode_robot_message(encode_sensor_message(1, 0, Q))  # our own reply echoed back
    with pytest.raises(WrongMessageType):
        decode_robot_message(encode_robot_message(1, 0, Q, Q, 0.0, mtype=MessageType.COMMAND))
    msg = egm_pb2.EgmRobot()
    msg.header.mtype = egm_pb2.EgmHeader.MSGTYPE_DATA
    msg.feedBack.joints.joints.extend([1.0, 2.0])  # 2 of 6
    with pytest.raises(EgmDecodeError):
        decode_robot_message(msg.SerializeToString())
    msg.feedBack.joints.joints.extend([3.0, math.nan, 5.0, 6.0])
    with pytest.raises(EgmDecodeError):
        decode_robot_message(msg.SerializeToString())


def test_sequence_tracker_gaps_duplicates_reordering_restart():
    tracker = SequenceTracker(treat_zero_as_restart=True)
    arrivals = [tracker.classify(s) for s in (5, 6, 6, 9, 8, 10, 0, 1)]
    assert arrivals == [
        Arrival.FIRST, Arrival.NEXT, Arrival.DUPLICATE, Arrival.GAP, Arrival.LATE,
        Arrival.NEXT, Arrival.RESTART, Arrival.NEXT,
    ]  # fmt: skip
    c = tracker.counts
    assert (c.received, c.lost, c.duplicates, c.late, c.restarts) == (8, 2, 1, 1, 1)


def test_sequence_tracker_wraps_uint32():
    tracker = SequenceTracker()
    assert tracker.classify(2**32 - 1) == Arrival.FIRST
    assert tracker.classify(0) == Arrival.NEXT
    assert tracker.classify(2**32 - 1) == Arrival.LATE
