"""The PC side of an EGM joint-streaming session: a UDP server that answers every robot cycle.

The robot controller is the UDP client and sends EgmRobot every 4 ms; it reuses its last
reference whenever no answer arrives, and nothing on its side watches the link (egm.md). So
this end is where safety lives:

- it answers each fresh robot message at once, from its own thread, with the newest
  joint target the caller set (so the reply latency does not depend on the caller's loop);
- it drains the socket and uses only the newest message (stale ones pile up otherwise);
- every command sent is finite, inside the IRB120 limits, within `max_step_rad` of the
  previous one and ramped: its velocity changes by at most `max_accel_rad_s2` per robot
  cycle (`cycle_s`, or longer if the robot's clock says so) (joint_command.py); a NaN/inf
  target is refused;
- on a comm timeout, a robot state that is not "EGM active", a message without a state the
  check needs, a robot session restart or a refused target it latches a fault: from then
  on the command brakes from where it was, within the same limits, to rest and stays there
  with zero speed until `clear_fault()`, and the fault is reported with why. It never
  jumps to the robot's measured position: the robot may lag the command by degrees, and
  the step limit binds what the robot is sent, not where it is. After a gap longer than
  the comm timeout the command goes on from rest: the robot stood on it all along.

Sockets and threads, but no Drake: EgmRobotInterface wraps this in a LeafSystem.
"""

import enum
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tipdrake.hardware.egm_messages import (
    EgmDecodeError,
    MciState,
    MotorState,
    RapidState,
    RobotFeedback,
    WrongMessageType,
    decode_robot_message,
    encode_sensor_message,
)
from tipdrake.hardware.joint_command import (
    InvalidJointTarget,
    RampLimits,
    brake_joint_command,
    ramp_joint_command,
    validate_joint_target,
)
from tipdrake.hardware.sequence import Arrival, SequenceCounts, SequenceTracker

_MAX_DATAGRAM = 65535
_MAX_DRAIN = 1000  # datagrams read per poll: bounded even under a flood


class EgmFault(enum.Enum):
    NONE = "none"
    COMM_TIMEOUT = "comm_timeout"  # no fresh robot message within comm_timeout_s
    MOTORS_OFF = "motors_off"  # motorState is not MOTORS_ON
    MCI_NOT_RUNNING = "mci_not_running"  # mciState is not MCI_RUNNING
    RAPID_STOPPED = "rapid_stopped"  # rapidExecState is RAPID_STOPPED
    SESSION_RESTART = "session_restart"  # robot seqno went back to 0 mid-session
    INVALID_TARGET = "invalid_target"  # the caller asked for a NaN/inf or mis-sized target
    PROTOCOL = "protocol"  # a robot message without a state the safety check needs


class EgmTimeoutError(TimeoutError):
    """No robot message arrived in time (at start-up: the robot is not streaming to us)."""


@dataclass
class EgmSessionConfig:
    """Where to listen and how cautious to be. Defaults suit the IRB120 at 250 Hz."""

    address: str = "127.0.0.1"  # the PC's address on the robot network ("0.0.0.0": all)
    port: int = 6510  # the UdpUc device's remote port on the controller
    comm_timeout_s: float = 0.1  # fault when no fresh robot message for this long
    first_message_timeout_s: float = 5.0  # how long start-up waits for the robot
    max_step_rad: float = 0.004  # per reply and joint (1 rad/s at 250 Hz)
    # Per joint. 10 rad/s^2: above every joint acceleration the experiment's trajectories
    # ask for, so the ramp follows them, while the 1 rad/s of the step limit takes 0.1 s to
    # reach and a stop from it 0.05 rad (v^2 / 2a).
    max_accel_rad_s2: float = 10.0
    cycle_s: float = 0.004  # the robot's EGM cycle: the least robot time a reply covers
    velocity_filter_tau_s: float = 0.01  # first-order filter on the differenced feedback

    def ramp_limits(self) -> RampLimits:
        """The command's limits per reply; ValueError naming a field that is not > 0 (a zero
        acceleration or cycle makes every command NaN, a zero step never moves)."""
        for name in ("max_step_rad", "max_accel_rad_s2", "cycle_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        return RampLimits(self.max_step_rad, self.max_accel_rad_s2)


@dataclass
class EgmCounters:
    datagrams: int = 0  # everything read from the socket
    malformed: int = 0  # did not parse, or no 6 finite feedback joints
    wrong_type: int = 0  # parsed, but header.mtype is not DATA
    drained: int = 0  # fresh but superseded by a newer message in the same drain
    replies: int = 0
    refused_targets: int = 0


@dataclass
class EgmStatus:
    """A consistent snapshot for monitors, logs and the CLI status line."""

    fault: EgmFault
    fault_message: str
    connected: bool  # a robot message has arrived
    robot_address: tuple[str, int] | None
    last_seqno: int | None
    seconds_since_feedback: float | None
    counters: EgmCounters = field(default_factory=EgmCounters)
    sequence: SequenceCounts = field(default_factory=SequenceCounts)

    @property
    def fault_text(self) -> str:
        """The one-line report of a fault, `EGM fault <code>: <why>` ("" when healthy): the
        code alone does not tell an operator what to fix, so every report carries the why."""
        if self.fault == EgmFault.NONE:
            return ""
        return f"EGM fault {self.fault.value}: {self.fault_message}"


def _state_fault(feedback: RobotFeedback) -> tuple[EgmFault, str]:
    if feedback.missing_states:
        missing = " and ".join(feedback.missing_states)
        return EgmFault.PROTOCOL, f"robot message without {missing}"
    if feedback.motor_state != MotorState.ON:
        return EgmFault.MOTORS_OFF, f"robot motors {feedback.motor_state.name}"
    if feedback.mci_state != MciState.RUNNING:
        return EgmFault.MCI_NOT_RUNNING, f"robot MCI state {feedback.mci_state.name}"
    if feedback.rapid_state == RapidState.STOPPED:
        return EgmFault.RAPID_STOPPED, "robot RAPID execution stopped"
    return EgmFault.NONE, ""


def _robot_interval(previous: RobotFeedback, feedback: RobotFeedback) -> float | None:
    """Seconds between two robot messages on the robot's clock (feedBack.time, else
    header.tm); None when it does not run forward by less than a second (a clock jump or a
    restart), since then it measures nothing."""
    if feedback.robot_time_s is not None and previous.robot_time_s is not None:
        dt = feedback.robot_time_s - previous.robot_time_s
    else:
        dt = ((feedback.tm_ms - previous.tm_ms) % (1 << 32)) * 1e-3
    return dt if 0.0 < dt < 1.0 else None


class EgmSession:
    """UDP server for one robot. Use `start()` for the background reply thread, or call
    `poll()` yourself (tests, benchmarks); never both.

    `clock` (monotonic seconds) times the robot's messages for the comm timeout and the
    status; a test that drives `poll()` can pass its own to make a timeout deterministic.
    """

    def __init__(
        self, config: EgmSessionConfig | None = None, clock: Callable[[], float] = time.monotonic
    ):
        self.config = config or EgmSessionConfig()
        self._limits = self.config.ramp_limits()
        self._clock = clock
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((self.config.address, self.config.port))
        except OSError as e:
            self._sock.close()
            raise OSError(
                f"EGM: cannot listen on {self.config.address}:{self.config.port}: {e}"
            ) from e
        self._sock.setblocking(False)
        self._lock = threading.Lock()
        self._new_feedback = threading.Condition(self._lock)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t0 = clock()
        self._sequence = SequenceTracker(treat_zero_as_restart=True)
        self._counters = EgmCounters()
        self._feedback: RobotFeedback | None = None
        self._feedback_rx_time: float | None = None
        self._robot_address: tuple[str, int] | None = None
        self._velocity = np.zeros(6)
        self._target: np.ndarray | None = None
        self._last_sent: np.ndarray | None = None
        self._command_velocity = np.zeros(6)  # rad/s over the last reply
        self._reply_seqno = 0
        self._fault = EgmFault.NONE
        self._fault_message = ""

    # -- lifecycle -------------------------------------------------------------------------

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (address, port); useful with port 0."""
        return self._sock.getsockname()

    def start(self) -> None:
        """Answer the robot from a daemon thread until close()."""
        if self._thread is not None:
            raise RuntimeError("EgmSession already started")
        self._thread = threading.Thread(target=self._run, name="egm-session", daemon=True)
        self._thread.start()

    def bring_to_rest(self, timeout_s: float = 1.0) -> bool:
        """Drop the target (set no new one after this), so the command brakes to rest, and
        wait until a reply has commanded rest, the robot stops streaming, or `timeout_s`.
        Returns whether the command is at rest (False at once without the reply thread).

        Call it before close() whenever the command may be moving: the robot reuses the
        last reply it got, so a port closed mid-motion stops its reference dead, the jump
        the ramp exists to avoid."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            self._target = None
            while not self._at_rest():
                remaining = deadline - time.monotonic()
                silent = (
                    self._feedback_rx_time is None
                    or self._clock() - self._feedback_rx_time > self.config.comm_timeout_s
                )
                if remaining <= 0 or self._thread is None or silent:
                    return False
                self._new_feedback.wait(min(remaining, self.config.comm_timeout_s))
            return True

    def close(self) -> None:
        """Stop the thread and release the port. The robot then sees no answers and, after
        its CommTimeout, stops with error 41822: RAPID's EGMStop ends the run."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        self._sock.close()

    def __enter__(self) -> "EgmSession":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.poll(0.005)

    # -- caller side -----------------------------------------------------------------------

    def set_target(self, q: np.ndarray) -> bool:
        """Set the joint target (rad) that the next replies move towards. A NaN/inf or
        mis-sized target is refused (returns False) and latches INVALID_TARGET: the robot
        holds, because a controller that produced it cannot be trusted for the next one."""
        try:
            q = validate_joint_target(q)
        except InvalidJointTarget as e:
            with self._lock:
                self._counters.refused_targets += 1
                self._latch(EgmFault.INVALID_TARGET, str(e))
            return False
        with self._lock:
            self._target = q.copy()
        return True

    def feedback(self) -> RobotFeedback | None:
        with self._lock:
            return self._feedback

    def velocity(self) -> np.ndarray:
        """Joint velocity (rad/s) from differenced feedback positions, filtered."""
        with self._lock:
            return self._velocity.copy()

    def last_command(self) -> np.ndarray | None:
        """The planned joints (rad) of the latest reply."""
        with self._lock:
            return None if self._last_sent is None else self._last_sent.copy()

    @property
    def fault(self) -> EgmFault:
        with self._lock:
            return self._fault

    def status(self) -> EgmStatus:
        with self._lock:
            age = None
            if self._feedback_rx_time is not None:
                age = self._clock() - self._feedback_rx_time
            return EgmStatus(
                fault=self._fault,
                fault_message=self._fault_message,
                connected=self._feedback is not None,
                robot_address=self._robot_address,
                last_seqno=self._sequence.newest,
                seconds_since_feedback=age,
                counters=EgmCounters(**vars(self._counters)),
                sequence=SequenceCounts(**vars(self._sequence.counts)),
            )

    def wait_for_first_message(self, timeout_s: float | None = None) -> RobotFeedback:
        """Block until the robot has sent a usable message; EgmTimeoutError otherwise."""
        timeout_s = self.config.first_message_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            with self._lock:
                if self._feedback is not None:
                    return self._feedback
                if self._thread is not None and remaining > 0:
                    self._new_feedback.wait(remaining)
                    continue
            if remaining <= 0:
                raise EgmTimeoutError(
                    f"EGM: no message from the robot on {self.config.address}:"
                    f"{self.config.port} within {timeout_s:g} s (is RAPID running EGMRunJoint,"
                    " and does its UdpUc device point at this address and port?)"
                )
            if self._thread is None:
                self.poll(min(remaining, 0.05))

    def clear_fault(self) -> bool:
        """Resume after a fault from the held command, never from the feedback: the
        command stays continuous (its value and its step), and until the caller sets a new
        target the hold goes on. Returns whether the fault was cleared.

        It clears only when the robot streams, is EGM-active again and every measured joint
        is within `max_step_rad` of the held command. A robot that sits elsewhere (its
        motors went off behind the command, a restart moved it) would otherwise close that
        gap on its own servo, a motion no one planned, just as resuming "from the feedback"
        would make the command jump to it. An active robot converges to the hold by itself;
        then the gap is no larger than one ordinary step and resuming is safe.
        """
        with self._lock:
            fresh = (
                self._feedback_rx_time is not None
                and self._clock() - self._feedback_rx_time < self.config.comm_timeout_s
            )
            if not fresh or self._feedback is None or not self._feedback.egm_active:
                return False
            held = self._feedback.q if self._last_sent is None else self._last_sent
            if np.max(np.abs(self._feedback.q - held)) > self.config.max_step_rad:
                return False
            self._fault, self._fault_message = EgmFault.NONE, ""
            self._target = None
            return True

    # -- the reply loop --------------------------------------------------------------------

    def poll(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for robot data, drain the socket, answer the newest fresh
        message. Returns whether one was answered. Also raises the comm-timeout fault."""
        readable, _, _ = select.select([self._sock], [], [], max(timeout_s, 0.0))
        newest: tuple[RobotFeedback, tuple[str, int], float] | None = None
        if readable:
            newest = self._drain()
        answered = False
        if newest is not None:
            feedback, address, rx_time = newest
            reply = self._accept(feedback, address, rx_time)
            try:
                self._sock.sendto(reply, address)
            except OSError:
                pass  # the robot end vanished: the comm timeout will report it
            else:
                with self._lock:
                    self._counters.replies += 1
            answered = True
        self._check_comm_timeout()
        return answered

    def _drain(self) -> tuple[RobotFeedback, tuple[str, int], float] | None:
        """Read every pending datagram; return the newest fresh robot message."""
        newest = None
        for _ in range(_MAX_DRAIN):
            try:
                data, address = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # e.g. ICMP port unreachable reported on Windows/Linux; nothing to read
            rx_time = self._clock()
            with self._lock:
                self._counters.datagrams += 1
                try:
                    feedback = decode_robot_message(data)
                except EgmDecodeError:
                    self._counters.malformed += 1
                    continue
                except WrongMessageType:
                    self._counters.wrong_type += 1
                    continue
                arrival = self._sequence.classify(feedback.seqno)
                if not SequenceTracker.is_fresh(arrival):
                    continue
                if arrival == Arrival.RESTART:
                    self._latch(EgmFault.SESSION_RESTART, "robot seqno restarted at 0")
                if newest is not None:
                    self._counters.drained += 1
                newest = (feedback, address, rx_time)
        return newest

    def _accept(self, feedback: RobotFeedback, address: tuple[str, int], rx_time: float) -> bytes:
        """Update state from the newest robot message and build the reply."""
        with self._lock:
            self._update_velocity(feedback)
            dt = self._reply_interval(feedback, rx_time)
            self._feedback, self._feedback_rx_time = feedback, rx_time
            self._robot_address = address
            fault, message = _state_fault(feedback)
            if fault != EgmFault.NONE:
                self._latch(fault, message)
            q_cmd = self._next_command(feedback, dt)
            self._reply_seqno += 1
            tm_ms = int((rx_time - self._t0) * 1000.0)
            self._new_feedback.notify_all()
            return encode_sensor_message(self._reply_seqno, tm_ms, q_cmd)

    def _reply_interval(self, feedback: RobotFeedback, rx_time: float) -> float:
        """The robot time (s) the reply to `feedback` covers: one robot cycle, as long as
        the robot's clock says its cycles take (at least `cycle_s`). Lock held, before
        `feedback` is stored.

        Per cycle, not per time since the message answered before: the robot applies one
        reference per cycle and stood on the old one through cycles whose messages were
        lost, so those add nothing a step may catch up (its step limit is per reply too).
        A robot that cycles slower, as the loopback rig does, gets the longer time.
        After a gap longer than the comm timeout (on either clock) the command's velocity
        is zero: the robot has stood on the last command all along, so going on at the
        old speed would restart a motion."""
        previous = self._feedback
        if previous is None:
            return self.config.cycle_s
        robot_dt = _robot_interval(previous, feedback) or self.config.cycle_s
        timeout = self.config.comm_timeout_s
        if rx_time - self._feedback_rx_time > timeout or robot_dt > timeout:
            self._command_velocity = np.zeros_like(self._command_velocity)
            return self.config.cycle_s
        cycles = (feedback.seqno - previous.seqno) % (1 << 32)
        if not 0 < cycles <= round(robot_dt / self.config.cycle_s):
            cycles = 1  # a restart or a stalled clock: the cycle count says nothing
        return max(robot_dt / cycles, self.config.cycle_s)

    def _next_command(self, feedback: RobotFeedback, dt: float) -> np.ndarray:
        """Ramp towards the target; brake to rest (and stay) on a fault or without one.
        Lock held. The first command starts from the robot's own position, at rest:
        nothing was sent before, so there is no command to continue from."""
        if self._last_sent is None:
            self._last_sent = feedback.q
        v_last = self._command_velocity
        if self._fault != EgmFault.NONE or self._target is None:
            q_cmd = brake_joint_command(self._last_sent, v_last, dt, self._limits)
        else:
            q_cmd = ramp_joint_command(self._last_sent, v_last, self._target, dt, self._limits)
        self._command_velocity = (q_cmd - self._last_sent) / dt
        self._last_sent = q_cmd
        return q_cmd

    def _at_rest(self) -> bool:
        """Lock held. Nothing commanded yet, or the last reply did not move the command."""
        return self._last_sent is None or not np.any(self._command_velocity)

    def _update_velocity(self, feedback: RobotFeedback) -> None:
        previous = self._feedback
        if previous is None:
            return
        dt = _robot_interval(previous, feedback)
        if dt is None:
            return  # clock jump or restart: keep the old estimate
        raw = (feedback.q - previous.q) / dt
        alpha = dt / (self.config.velocity_filter_tau_s + dt)
        self._velocity = self._velocity + alpha * (raw - self._velocity)

    def _check_comm_timeout(self) -> None:
        with self._lock:
            if self._feedback_rx_time is None or self._fault != EgmFault.NONE:
                return
            age = self._clock() - self._feedback_rx_time
            if age > self.config.comm_timeout_s:
                self._velocity = np.zeros(6)
                self._latch(
                    EgmFault.COMM_TIMEOUT,
                    f"no robot message for {age * 1000:.0f} ms "
                    f"(limit {self.config.comm_timeout_s * 1000:.0f} ms)",
                )

    def _latch(self, fault: EgmFault, message: str) -> None:
        """Keep the first fault (the cause); later ones are consequences. Lock held."""
        if self._fault == EgmFault.NONE:
            self._fault, self._fault_message = fault, message
