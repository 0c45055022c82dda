"""EgmSession on loopback: against the emulator with faults, and against a hand-driven socket.

Loopback tests run the session's thread and the emulator's thread for well under a second
each; assertions are about behaviour (faults, counters, step sizes), never about timing.
The fault-during-a-ramp tests drive `poll()` themselves, in lock step with a test-side robot
and a test clock: they are deterministic.
"""

import re
import socket
import time
from collections.abc import Callable

import numpy as np
import pytest

from tipdrake.hardware import egm_pb2
from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmFaultInjection, EgmRobotEmulator
from tipdrake.hardware.egm_messages import (
    MotorState,
    decode_sensor_message,
    encode_robot_message,
    encode_sensor_message,
)
from tipdrake.hardware.egm_session import EgmFault, EgmSession, EgmSessionConfig, EgmTimeoutError
from tipdrake.hardware.joint_model import FirstOrderJointModel

MAX_STEP = 0.004
CYCLE = 0.004
STEP_CHANGE = EgmSessionConfig().max_accel_rad_s2 * CYCLE**2  # rad per reply, per reply
Q0 = np.array([0.0, 0.1, -0.1, 0.0, 0.5, 0.0])
TOL = 1e-12  # rad: rounding


# The emulator runs as a thread of the test's process, where a loaded machine can stall it
# for longer than a real arm's comm timeout; tests not about the timeout allow this much.
SLACK_COMM_TIMEOUT_S = 1.0


@pytest.fixture
def session():
    s = EgmSession(
        EgmSessionConfig(port=0, comm_timeout_s=SLACK_COMM_TIMEOUT_S, max_step_rad=MAX_STEP)
    )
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_robot_stops_sending_session_reports_comm_timeout_and_holds(session):
    faults = EgmFaultInjection(stop_sending_after_s=0.3)
    run_pair(session, faults, Q0 + 0.5, seconds=0.3 + SLACK_COMM_TIMEOUT_S + 0.5)
    status = session.status()
    assert status.fault == EgmFault.COMM_TIMEOUT
    assert "no robot message" in status.fault_message
    assert np.all(session.velocity() == 0.0)


def test_motors_off_latches_fault_and_brakes_the_command_to_rest(session):
    faults = EgmFaultInjection(motors_off_after_s=0.2)
    emulator = run_pair(session, faults, Q0 + 0.5, seconds=0.5)
    assert session.fault == EgmFault.MOTORS_OFF
    assert session.feedback().motor_state == MotorState.OFF
    # the command ramps down to rest where it is (it never falls back to the arm, which
    # lags it): every step and change of step within the limits, the last ones zero
    # (the change of step per reply is checked in lock step below: here the threads'
    # timing decides how much robot time each reply covers)
    commands = np.array([q for _, q in emulator.received_commands])
    steps = np.diff(commands, axis=0)
    assert np.abs(steps).max() <= MAX_STEP + TOL
    np.testing.assert_array_equal(steps[-10:], 0.0)
    np.testing.assert_allclose(emulator.reference(), session.last_command(), rtol=0, atol=TOL)
    assert np.abs(session.feedback().q - session.last_command()).max() > MAX_STEP


def test_nan_target_is_refused_and_latches_hold(session):
    emulator = run_pair(session, EgmFaultInjection(), Q0 + 0.05, seconds=0.1)
    assert session.set_target(np.array([0, 0, np.nan, 0, 0, 0])) is False
    assert session.fault == EgmFault.INVALID_TARGET
    assert session.status().counters.refused_targets == 1
    assert all(np.all(np.isfinite(q)) for _, q in emulator.received_commands)


def wait_until(predicate, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.002)
    return predicate()


def test_bring_to_rest_brakes_a_moving_command_within_the_limits(session):
    emulator = EgmRobotEmulator(EgmEmulatorConfig(port=session.local_address[1], q0=list(Q0)))
    session.start()
    emulator.start()
    try:
        session.wait_for_first_message(2.0)
        session.set_target(Q0 + 1.0)
        assert wait_until(lambda: len(emulator.received_commands) > 40)
        assert session.bring_to_rest(2.0) is True
        stopped = len(emulator.received_commands)
        held = session.last_command()
        assert wait_until(lambda: len(emulator.received_commands) > stopped + 10)
    finally:
        emulator.stop()
    commands = np.array([q for _, q in emulator.received_commands])
    steps = np.diff(commands, axis=0)
    assert np.abs(steps[: stopped - 5]).max() > 10 * STEP_CHANGE  # it was moving fast
    assert np.abs(steps).max() <= MAX_STEP + TOL
    # (the wire carries degrees: a decoded command can differ from the session's by an ulp)
    rest = np.flatnonzero(np.all(np.abs(commands - held) <= TOL, axis=1))[0]
    np.testing.assert_allclose(
        commands[rest:], np.broadcast_to(held, commands[rest:].shape), atol=TOL, rtol=0
    )
    assert len(commands) - rest > 10  # and it stayed there
    assert np.all(held < Q0 + 1.0)  # stopped short of the target


@pytest.mark.parametrize("field", ["max_step_rad", "max_accel_rad_s2", "cycle_s"])
def test_a_limit_that_is_not_positive_is_refused_before_the_port_opens(field):
    config = EgmSessionConfig(port=0, **{field: 0.0})
    with pytest.raises(ValueError, match=f"{field} must be > 0"):
        EgmSession(config)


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


def poll_until_read(session, datagrams: int, deadline_s: float = 5.0) -> int:
    """Poll until the session has read `datagrams` in all (the deadline only catches a
    broken session); returns how many polls answered."""
    answered, deadline = 0, time.monotonic() + deadline_s
    while session.status().counters.datagrams < datagrams and time.monotonic() < deadline:
        answered += session.poll(0.05)
    return answered


def test_drain_answers_only_the_newest_fresh_message_and_step_is_limited(session, robot):
    """Whatever part of the burst the kernel has delivered when the session polls: every
    fresh message is answered or drained exactly once, the late and the duplicate are
    neither, and the first reply is one ramp step."""
    robot.feedback(1)
    session.poll(0.5)
    first = robot.reply()
    np.testing.assert_allclose(first.q, Q0, atol=1e-12)  # no target yet: hold
    session.set_target(Q0 + 1.0)
    for seqno in (2, 3, 4, 3, 4):  # a burst with a late and a duplicate packet
        robot.feedback(seqno)
    answered = poll_until_read(session, datagrams=6)
    status = session.status()
    assert answered >= 1 and answered + status.counters.drained == 3  # the fresh 2, 3, 4
    reply = robot.reply()
    # the first step from rest is one step change (the ramp), not a clipped full step
    np.testing.assert_allclose(reply.q - Q0, STEP_CHANGE, atol=1e-15)
    np.testing.assert_array_equal(reply.qd, np.zeros(6))
    assert status.last_seqno == 4
    assert (status.sequence.duplicates, status.sequence.late) == (1, 1)


def test_seqno_restart_mid_session_is_a_fault(session, robot):
    for seqno in (10, 11, 0):
        robot.feedback(seqno)
        session.poll(0.5)
    assert session.fault == EgmFault.SESSION_RESTART


# -- faults during a fast ramp, in lock step ---------------------------------------------------

STEP_TARGET = Q0 + np.radians(10.0) * np.array([1, -1, 1, 1, -1, 1])  # a 10 deg step
FAULT_REPLY = 35  # the ramp is at its full speed (max step per reply) by then
COMM_TIMEOUT = 0.1


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class LockstepRobot:
    """The controller in lock step with the session: each `cycle()` advances the test
    clock by 4 ms, sends one EgmRobot, lets the session `poll()` and reads its reply
    (blocking on the socket, never on time), then moves the joints with ABB's first-order
    law towards the newest reply, reusing the last one when none came (as the controller
    does). Motors off freeze the joints."""

    def __init__(self, session: EgmSession, clock: FakeClock):
        self.session, self.clock = session, clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.model = FirstOrderJointModel(Q0)
        self.q_ref = Q0.copy()
        self.cycles = 0
        self.seqno = 1
        self.motor_state = MotorState.ON
        self.replies: list[np.ndarray] = []
        self.answered: list[int] = []  # the robot cycle of each reply

    def message(self) -> bytes:
        return encode_robot_message(
            self.seqno, 4 * self.cycles, self.model.position(), self.q_ref,
            CYCLE * self.cycles, motor_state=self.motor_state,
        )  # fmt: skip

    def cycle(self, alter: Callable[[bytes], bytes] | None = None, silent: bool = False) -> None:
        """One cycle; `alter` turns this cycle's message into the datagram sent."""
        self.clock.now += CYCLE
        self.cycles += 1
        if silent:
            self.session.poll(0.0)
        else:
            message = self.message()
            self.sock.sendto(
                message if alter is None else alter(message), self.session.local_address
            )
            self.seqno += 1
            if self.session.poll(1.0):
                self.q_ref = decode_sensor_message(self.sock.recv(65535)).q
                self.replies.append(self.q_ref)
                self.answered.append(self.cycles)
        if self.motor_state == MotorState.ON:
            self.model.step(self.q_ref, np.zeros(6), CYCLE)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def lockstep():
    clock = FakeClock()
    session = EgmSession(
        EgmSessionConfig(port=0, comm_timeout_s=COMM_TIMEOUT, max_step_rad=MAX_STEP), clock=clock
    )
    robot = LockstepRobot(session, clock)
    yield session, robot
    robot.close()
    session.close()


def truncated_before_states(message: bytes) -> bytes:
    """The datagram cut where motorState (field 4) begins, as a truncation can: it still
    parses, with header, feedback and planned joints, but says nothing of the robot's state."""
    msg = egm_pb2.EgmRobot.FromString(message)
    for name in ("motorState", "mciState", "mciConvergenceMet", "rapidExecState"):
        msg.ClearField(name)
    prefix = msg.SerializeToString()
    assert message.startswith(prefix)  # fields go out in number order: a true truncation
    return prefix


def inject(fault: str, session: EgmSession, robot: LockstepRobot) -> None:
    """Start `fault` at this robot cycle."""
    if fault == "nan_target":
        assert session.set_target(np.full(6, np.nan)) is False
    elif fault == "motors_off":
        robot.motor_state = MotorState.OFF
    elif fault == "restart":
        robot.seqno = 0
    elif fault == "comm_loss":
        for _ in range(round(1.2 * COMM_TIMEOUT / CYCLE)):
            robot.cycle(silent=True)
    elif fault == "truncated":
        robot.cycle(truncated_before_states)


FAULTS = {
    "nan_target": (EgmFault.INVALID_TARGET, r"non-finite joint target \[nan, .*\]"),
    "motors_off": (EgmFault.MOTORS_OFF, r"robot motors OFF"),
    "restart": (EgmFault.SESSION_RESTART, r"robot seqno restarted at 0"),
    "comm_loss": (EgmFault.COMM_TIMEOUT, r"no robot message for 10\d ms \(limit 100 ms\)"),
    "truncated": (EgmFault.PROTOCOL, r"robot message without motorState and mciState"),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_fault_during_a_fast_ramp_brakes_to_rest_within_every_limit(lockstep, fault):
    session, robot = lockstep
    robot.cycle()
    session.set_target(STEP_TARGET)
    while len(robot.replies) < FAULT_REPLY:
        robot.cycle()
    steps = np.diff(robot.replies, axis=0)
    assert np.abs(steps[-1]).max() == pytest.approx(MAX_STEP)  # at full speed
    q_fault, step_fault = robot.replies[-1], steps[-1]
    inject(fault, session, robot)
    for _ in range(60):
        robot.cycle()

    code, message = FAULTS[fault]
    status = session.status()
    assert status.fault == code and re.fullmatch(message, status.fault_message)
    assert status.fault_text == f"EGM fault {code.value}: {status.fault_message}"
    replies = np.array(robot.replies)
    steps = np.diff(replies, axis=0)
    changes = np.diff(steps, axis=0)
    assert np.abs(steps).max() <= MAX_STEP + TOL
    consecutive = np.diff(robot.answered)[1:] == 1  # step changes the robot applies as such
    assert np.abs(changes[consecutive]).max() <= STEP_CHANGE + TOL
    np.testing.assert_array_equal(steps[-20:], 0.0)  # at rest, and it stays there
    travel = np.abs(replies[-1] - q_fault)
    v = np.abs(step_fault) / CYCLE
    assert np.all(travel <= v**2 / (2 * session.config.max_accel_rad_s2) + TOL)  # v^2 / 2a
    if fault == "comm_loss":
        # the robot stood on its last command through the gap: the hold starts from rest
        assert not consecutive.all()
        np.testing.assert_array_equal(replies[FAULT_REPLY], replies[FAULT_REPLY - 1])
    else:
        assert consecutive.all()
        assert travel.max() > MAX_STEP  # it braked: it did not stop dead in one reply
    after = np.degrees(np.abs(steps[FAULT_REPLY - 1 :]).max())
    change = np.degrees(np.abs(changes[FAULT_REPLY - 2 :][consecutive[FAULT_REPLY - 2 :]]).max())
    print(
        f"{fault}: after the fault, largest per-reply step {after:.3f} deg (limit "
        f"{np.degrees(MAX_STEP):.3f}), largest change of step {change:.4f} deg (limit "
        f"{np.degrees(STEP_CHANGE):.4f}), then at rest"
    )


def test_garbage_datagram_during_a_ramp_is_counted_and_the_ramp_goes_on(lockstep):
    session, robot = lockstep
    robot.cycle()
    session.set_target(STEP_TARGET)
    while len(robot.replies) < FAULT_REPLY:
        robot.cycle()
    robot.cycle(lambda message: message[:3])  # does not parse: no reply this cycle
    while len(robot.replies) < 120:
        robot.cycle()
    assert session.fault == EgmFault.NONE
    assert session.status().counters.malformed == 1
    steps = np.diff(robot.replies, axis=0)
    assert np.abs(steps).max() <= MAX_STEP + TOL
    assert np.abs(np.diff(steps, axis=0)).max() <= STEP_CHANGE + TOL
    np.testing.assert_allclose(robot.replies[-1], STEP_TARGET, atol=TOL)  # on the target


def test_clear_fault_resumes_from_the_held_command_once_the_robot_is_there(lockstep):
    session, robot = lockstep
    robot.cycle()
    session.set_target(STEP_TARGET)
    while len(robot.replies) < FAULT_REPLY:
        robot.cycle()
    robot.motor_state = MotorState.OFF  # the arm stops behind the command
    for _ in range(40):
        robot.cycle()
    held = session.last_command()
    assert session.clear_fault() is False  # motors still off
    robot.motor_state = MotorState.ON
    robot.cycle()
    assert np.abs(robot.model.position() - held).max() > MAX_STEP
    assert session.clear_fault() is False  # active, but the arm is far from the hold
    while np.abs(session.feedback().q - held).max() > MAX_STEP:
        robot.cycle()  # the arm's own servo closes the gap to the held command
    np.testing.assert_array_equal(session.last_command(), held)  # the hold never moved
    assert session.clear_fault() is True and session.fault == EgmFault.NONE
    robot.cycle()  # no target after the clear: the hold goes on
    np.testing.assert_array_equal(robot.replies[-1], held)
    session.set_target(held + 1.0)
    robot.cycle()
    np.testing.assert_allclose(robot.replies[-1] - held, STEP_CHANGE, atol=1e-15)
