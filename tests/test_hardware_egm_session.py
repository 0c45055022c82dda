"""EgmSession on loopback: against the emulator with faults, and against a hand-driven socket.

Loopback tests run the session's thread and the emulator's thread for well under a second
each; assertions are about behaviour (faults, counters, step sizes), never about timing.
"""

import socket
import time

import numpy as np
import pytest

from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmFaultInjection, EgmRobotEmulator
from tipdrake.hardware.egm_messages import (
    MotorState,
    decode_sensor_message,
    encode_robot_message,
    encode_sensor_message,
)
from tipdrake.hardware.egm_session import EgmFault, EgmSession, EgmSessionConfig, EgmTimeoutError

MAX_STEP = 0.004
Q0 = np.array([0.0, 0.1, -0.1, 0.0, 0.5, 0.0])


@pytest.fixture
def session():
    s = EgmSession(EgmSessionConfig(port=0, comm_timeout_s=0.25, max_step_rad=MAX_STEP))
    yield s
    s.close()


def run_pair(session, faults, target, seconds):
    """Run session + emulator threads for `seconds` with `target` set after the first message."""
    emulator = EgmRobotEmulator(
        EgmEmulatorConfig(port=session.local_address[1], q0=list(Q0), faults=faults)
    )
    session.start()
    emulator.start()
    try:
        session.wait_for_first_message(2.0)
        session.set_target(target)
        time.sleep(seconds)
    finally:
        emulator.stop()
    return emulator


def max_commanded_step(emulator) -> float:
    commands = np.array([q for _, q in emulator.received_commands])
    return float(np.abs(np.diff(commands, axis=0)).max())


def test_lossy_delayed_duplicated_reordered_link_keeps_running_within_step_limit(session):
    faults = EgmFaultInjection(
        loss=0.2, delay_spike_probability=0.02, delay_spike_s=0.05, duplicate=0.1,
        reorder=0.1, seed=3,
    )  # fmt: skip
    target = Q0 + np.array([0.3, -0.2, 0.0, 0.1, 0.0, 0.0])
    emulator = run_pair(session, faults, target, seconds=1.0)
    status = session.status()
    assert status.fault == EgmFault.NONE, status.fault_message
    s = emulator.stats
    assert s.lost > 0 and s.duplicated > 0 and s.reordered > 0 and s.delayed > 0
    assert status.sequence.duplicates > 0 and status.sequence.late > 0
    assert status.sequence.lost > 0
    assert status.counters.drained > 0  # delay spikes deliver bursts: only the newest is used
    assert max_commanded_step(emulator) <= MAX_STEP + 1e-12
    # the reference made progress towards the target (0.3 rad at <= 4 mrad per reply)
    assert emulator.reference()[0] > Q0[0] + 0.1


def test_robot_stops_sending_session_reports_comm_timeout_and_holds(session):
    faults = EgmFaultInjection(stop_sending_after_s=0.3)
    run_pair(session, faults, Q0 + 0.5, seconds=0.8)
    status = session.status()
    assert status.fault == EgmFault.COMM_TIMEOUT
    assert "no robot message" in status.fault_message
    assert np.all(session.velocity() == 0.0)


def test_motors_off_latches_fault_and_commands_the_feedback_position(session):
    faults = EgmFaultInjection(motors_off_after_s=0.2)
    emulator = run_pair(session, faults, Q0 + 0.5, seconds=0.5)
    assert session.fault == EgmFault.MOTORS_OFF
    feedback = session.feedback()
    assert feedback.motor_state == MotorState.OFF
    # after the fault every reply is the robot's own position (a stop, not a motion step:
    # the reference falls back from where it led the arm to where the arm is)
    np.testing.assert_allclose(emulator.reference(), feedback.q, atol=1e-9)


def test_nan_target_is_refused_and_latches_hold(session):
    emulator = run_pair(session, EgmFaultInjection(), Q0 + 0.05, seconds=0.1)
    assert session.set_target(np.array([0, 0, np.nan, 0, 0, 0])) is False
    assert session.fault == EgmFault.INVALID_TARGET
    assert session.status().counters.refused_targets == 1
    assert all(np.all(np.isfinite(q)) for _, q in emulator.received_commands)


def test_first_message_timeout_is_a_clear_error(session):
    with pytest.raises(EgmTimeoutError, match="no message from the robot"):
        session.wait_for_first_message(0.05)


class FakeRobot:
    """A bare UDP client: sends exactly the datagrams a test wants."""

    def __init__(self, session):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.target = session.local_address

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def feedback(self, seqno: int, q=Q0, **kwargs) -> None:
        self.send(encode_robot_message(seqno, 4 * seqno, q, q, 0.004 * seqno, **kwargs))

    def reply(self):
        return decode_sensor_message(self.sock.recv(65535))

    def close(self):
        self.sock.close()


@pytest.fixture
def robot(session):
    r = FakeRobot(session)
    yield r
    r.close()


def poll_until_idle(session) -> int:
    answered = 0
    while session.poll(0.05):
        answered += 1
    return answered


def test_malformed_and_wrong_type_datagrams_are_counted_and_ignored(session, robot):
    robot.send(b"\xff\xfe\xfd")
    robot.send(b"")
    robot.send(encode_sensor_message(1, 0, Q0))  # an EgmSensor: wrong message type
    robot.feedback(1)
    assert poll_until_idle(session) == 1
    counters = session.status().counters
    assert (counters.malformed, counters.wrong_type, counters.replies) == (2, 1, 1)
    assert robot.reply().seqno == 1
    assert session.fault == EgmFault.NONE


def test_drain_answers_only_the_newest_and_step_is_limited(session, robot):
    robot.feedback(1)
    session.poll(0.5)
    first = robot.reply()
    np.testing.assert_allclose(first.q, Q0, atol=1e-12)  # no target yet: hold
    session.set_target(Q0 + 1.0)
    for seqno in (2, 3, 4, 3, 4):  # a burst with a late and a duplicate packet
        robot.feedback(seqno)
    time.sleep(0.05)
    assert poll_until_idle(session) == 1
    reply = robot.reply()
    np.testing.assert_allclose(reply.q - Q0, MAX_STEP, atol=1e-12)
    np.testing.assert_array_equal(reply.qd, np.zeros(6))
    status = session.status()
    assert status.last_seqno == 4
    assert status.counters.drained == 2
    assert (status.sequence.duplicates, status.sequence.late) == (1, 1)


def test_seqno_restart_mid_session_is_a_fault(session, robot):
    for seqno in (10, 11, 0):
        robot.feedback(seqno)
        session.poll(0.5)
    assert session.fault == EgmFault.SESSION_RESTART


def test_clear_fault_resumes_from_the_feedback(session, robot):
    robot.feedback(1, motor_state=MotorState.OFF)
    session.poll(0.5)
    assert session.fault == EgmFault.MOTORS_OFF
    assert session.clear_fault() is False  # still off
    robot.feedback(2)
    session.poll(0.5)
    assert session.clear_fault() is True
    assert session.fault == EgmFault.NONE
