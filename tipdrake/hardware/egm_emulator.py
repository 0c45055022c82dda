"""A robot-side EGM emulator: plays the IRB120 controller for dry runs and loopback tests.

Like the controller it is the UDP client: every cycle (4 ms) it sends an EgmRobot with its
feedback joints, the planned (reference) joints and the state enums to the PC, reads whatever
EgmSensor replies arrived, keeps the newest and reuses the last reference when none came.
The joints follow the reference through a `JointModel` (joint_model.py), so a Drake plant can
stand in for the default first-order model.

Faults are injected on the robot -> PC direction, which is what the PC side must survive:
packet loss, delay spikes (a stall, then a burst), duplicates, reordering, going silent, and
the motors switching off. All randomness comes from one seeded generator.
"""

import collections
import heapq
import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from tipdrake.hardware.egm_messages import (
    EgmDecodeError,
    MotorState,
    WrongMessageType,
    decode_sensor_message,
    encode_robot_message,
)
from tipdrake.hardware.joint_model import FirstOrderJointModel, JointModel
from tipdrake.hardware.sequence import SequenceTracker
from tipdrake.hardware.socket_loop import SocketLoop

_MAX_DATAGRAM = 65535


@dataclass
class EgmFaultInjection:
    """Probabilities are per robot message; times are from the emulator's start."""

    loss: float = 0.0  # message never sent
    delay_spike_probability: float = 0.0  # a spike starts at this message
    delay_spike_s: float = 0.05  # messages in a spike are held, then sent in a burst
    duplicate: float = 0.0  # message sent twice
    reorder: float = 0.0  # message swapped with the next one
    stop_sending_after_s: float | None = None  # the robot goes silent
    motors_off_after_s: float | None = None  # motorState becomes MOTORS_OFF, joints stop
    seed: int = 0


@dataclass
class EgmEmulatorConfig:
    host: str = "127.0.0.1"  # the PC running EgmSession
    port: int = 6510
    cycle_s: float = 0.004
    q0: list[float] = field(default_factory=lambda: [0.0] * 6)  # rad
    gain_per_s: float = 5.0  # the first-order model's k (egm.md default)
    faults: EgmFaultInjection = field(default_factory=EgmFaultInjection)


@dataclass
class EgmEmulatorStats:
    cycles: int = 0
    sent: int = 0  # datagrams actually sent (duplicates included)
    lost: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0
    replies: int = 0
    bad_replies: int = 0  # malformed or not MSGTYPE_CORRECTION
    stale_replies: int = 0  # duplicate or older reply seqno


class EgmRobotEmulator(SocketLoop):
    """Run with start()/stop() (a thread at the cycle rate) or drive `cycle()` yourself."""

    thread_name = "egm-emulator"

    def __init__(self, config: EgmEmulatorConfig | None = None, model: JointModel | None = None):
        self.config = config or EgmEmulatorConfig()
        self.model = model or FirstOrderJointModel(
            np.array(self.config.q0), gain_per_s=self.config.gain_per_s
        )
        self.stats = EgmEmulatorStats()
        # (reply seqno, planned joints rad) of every accepted reply, for tests and monitors
        self.received_commands: collections.deque[tuple[int, np.ndarray]] = collections.deque(
            maxlen=100_000
        )
        self._faults = self.config.faults
        self._rng = np.random.default_rng(self._faults.seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((self.config.host, 0))
        self._sock.setblocking(False)
        self._target = (self.config.host, self.config.port)
        self._reply_sequence = SequenceTracker()
        q = self.model.position()
        self._q_ref = q
        self._qd_ref = np.zeros_like(q)
        self._seqno = 0
        self._t0: float | None = None
        self._outbox: list[tuple[float, int, bytes]] = []  # heap of (release time, order, data)
        self._order = 0
        self._held_back: bytes | None = None
        self._spike_until = -1.0
        self._lock = threading.Lock()
        self._init_loop()

    def reference(self) -> np.ndarray:
        """The planned joints (rad) the robot currently tracks."""
        with self._lock:
            return self._q_ref.copy()

    def position(self) -> np.ndarray:
        with self._lock:
            return self.model.position()

    def motors_on(self, now_s: float) -> bool:
        off_at = self._faults.motors_off_after_s
        return off_at is None or now_s < off_at

    def _run(self) -> None:
        next_cycle = time.monotonic()
        while not self._stop.is_set():
            self.cycle(time.monotonic())
            next_cycle += self.config.cycle_s
            delay = next_cycle - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_cycle = time.monotonic()  # fell behind: do not try to catch up

    def cycle(self, now: float) -> None:
        """One controller cycle at monotonic time `now`: read replies, move, send feedback."""
        if self._t0 is None:
            self._t0 = now
        t = now - self._t0
        with self._lock:
            self._read_replies()
            motors_on = self.motors_on(t)
            if motors_on:
                self.model.step(self._q_ref, self._qd_ref, self.config.cycle_s)
            q = self.model.position()
            data = encode_robot_message(
                seqno=self._seqno,
                tm_ms=int(t * 1000.0),
                q=q,
                q_planned=self._q_ref,
                robot_time_s=t,
                motor_state=MotorState.ON if motors_on else MotorState.OFF,
            )
            self._seqno += 1
            self.stats.cycles += 1
            stop_at = self._faults.stop_sending_after_s
            if stop_at is None or t < stop_at:
                self._enqueue(data, now)
            self._flush(now)

    def _read_replies(self) -> None:
        newest = None
        while True:
            try:
                data, _ = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # ICMP "port unreachable" from a PC that is not listening yet
            try:
                command = decode_sensor_message(data)
            except (EgmDecodeError, WrongMessageType):
                self.stats.bad_replies += 1
                continue
            self.stats.replies += 1
            if not SequenceTracker.is_fresh(self._reply_sequence.classify(command.seqno)):
                self.stats.stale_replies += 1
                continue
            if command.q is not None:
                self.received_commands.append((command.seqno, command.q))
                newest = command
        if newest is not None:
            self._q_ref = newest.q
            self._qd_ref = np.zeros_like(newest.q) if newest.qd is None else newest.qd

    def _enqueue(self, data: bytes, now: float) -> None:
        f = self._faults
        if self._rng.random() < f.loss:
            self.stats.lost += 1
            return
        if now >= self._spike_until and self._rng.random() < f.delay_spike_probability:
            self._spike_until = now + f.delay_spike_s
        release = now
        if now < self._spike_until:
            release = self._spike_until
            self.stats.delayed += 1
        copies = [data]
        if self._rng.random() < f.duplicate:
            copies.append(data)
            self.stats.duplicated += 1
        if self._held_back is None and self._rng.random() < f.reorder:
            self._held_back = data  # goes out right after the next message
            self.stats.reordered += 1
            copies = copies[1:]
        elif self._held_back is not None:
            copies.append(self._held_back)
            self._held_back = None
        for copy in copies:
            heapq.heappush(self._outbox, (release, self._order, copy))
            self._order += 1

    def _flush(self, now: float) -> None:
        while self._outbox and self._outbox[0][0] <= now:
            _, _, data = heapq.heappop(self._outbox)
            try:
                self._sock.sendto(data, self._target)
                self.stats.sent += 1
            except OSError:
                pass  # nobody listening yet: the real controller does not care either
