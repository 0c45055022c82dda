"""The tilt stream: theta from another process (vision, motion capture, the rig) over UDP.

The experiment needs the object's tilt about its pivot axis at the camera rate. On the real
rig it may come from a separate process (a vision pipeline on another PC, a motion-capture
system) or, in a loopback dry run, from the simulated rig (`tipdrake egm-sim --tilt-port`).
That process sends one small datagram per frame; `UdpTiltSource` turns the stream into the
ports TagTilt and TruthTilt have (`theta`, `tag_visible`, `tilt_age`), so nothing above it
can tell where the tilt came from.

Wire format "tipdrake-tilt/1": one 32-byte big-endian datagram per frame

    offset size  field
    0      4     magic b"TILT"
    4      1     version (1)
    5      1     flags: bit 0 = tag visible (theta valid)
    6      2     reserved (0)
    8      4     seq: uint32, +1 per frame, wraps
    12     4     age_us: uint32, how old the frame was when sent (exposure -> send), us
    16     8     theta: float64, rad, about the pivot axis, 0 at rest, + while tipping
    24     8     sender_time: float64, s, the sender's own clock (diagnostics only)

SI units on the wire (this is our protocol, not a vendor's). The receiver's notion of the
frame's age is age_us plus the time since arrival, measured with its own clock: the two
machines' clocks are never compared. A frame with the visible flag clear says "I looked and
did not see the tag" (its theta is ignored), which is different from silence: both make
tilt_age grow, and the safety monitor acts on that age.

Sections: pure encode/decode (no sockets), the sender, the receiver thread, the LeafSystem.
No `from __future__ import annotations`: pydrake's yaml loader needs UdpTiltConfig's real
annotation types.
"""

import math
import socket
import struct
import threading
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from tipdrake.hardware.sequence import SequenceCounts, SequenceTracker

MAGIC = b"TILT"
VERSION = 1
_FORMAT = struct.Struct("!4sBBHIIdd")
DATAGRAM_SIZE = _FORMAT.size  # 32
_FLAG_VISIBLE = 0x01
_MAX_AGE_US = 0xFFFFFFFF


# -- wire format (pure) -----------------------------------------------------------------------


class TiltDecodeError(ValueError):
    """A datagram that is not a valid tipdrake-tilt/1 frame."""


@dataclass(frozen=True)
class TiltFrame:
    """One tilt measurement as sent: theta in rad, age in s at the moment of sending."""

    seq: int
    theta: float
    visible: bool
    age_s: float = 0.0
    sender_time: float = 0.0


def encode_tilt(frame: TiltFrame) -> bytes:
    """The 32-byte datagram of a frame. A visible frame needs a finite theta (a NaN would
    reach the estimator); the age is clipped to the field's range."""
    if frame.visible and not math.isfinite(frame.theta):
        raise ValueError(f"a visible tilt frame needs a finite theta, got {frame.theta}")
    theta = frame.theta if math.isfinite(frame.theta) else 0.0
    age_us = int(min(max(frame.age_s, 0.0) * 1e6, _MAX_AGE_US))
    flags = _FLAG_VISIBLE if frame.visible else 0
    return _FORMAT.pack(
        MAGIC, VERSION, flags, 0, frame.seq % (1 << 32), age_us, theta, frame.sender_time
    )


def decode_tilt(data: bytes) -> TiltFrame:
    """Parse a datagram; TiltDecodeError on a wrong size, magic, version or a visible frame
    whose theta is not finite."""
    if len(data) != DATAGRAM_SIZE:
        raise TiltDecodeError(f"tilt datagram of {len(data)} bytes, expected {DATAGRAM_SIZE}")
    magic, version, flags, _, seq, age_us, theta, sender_time = _FORMAT.unpack(data)
    if magic != MAGIC:
        raise TiltDecodeError(f"bad magic {magic!r}")
    if version != VERSION:
        raise TiltDecodeError(f"unsupported tilt protocol version {version}")
    visible = bool(flags & _FLAG_VISIBLE)
    if visible and not math.isfinite(theta):
        raise TiltDecodeError(f"visible frame with non-finite theta {theta}")
    return TiltFrame(seq, theta, visible, age_us * 1e-6, sender_time)


# -- sender -----------------------------------------------------------------------------------


class UdpTiltSender:
    """Publishes tilt frames to the PC running `tipdrake run` (numbering them itself)."""

    def __init__(self, address: str, port: int):
        self.destination = (address, int(port))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._seq = 0
        self.sent = 0

    def send(self, theta: float, visible: bool = True, age_s: float = 0.0) -> None:
        """Send one frame. A missing receiver is not an error (UDP: the PC may start later)."""
        frame = TiltFrame(self._seq, float(theta), bool(visible), age_s, time.monotonic())
        self._seq = (self._seq + 1) % (1 << 32)
        try:
            self._sock.sendto(encode_tilt(frame), self.destination)
        except OSError:
            return  # e.g. ICMP port unreachable from an earlier send: nobody listening yet
        self.sent += 1

    def close(self) -> None:
        self._sock.close()


# -- receiver ---------------------------------------------------------------------------------


@dataclass
class UdpTiltConfig:
    """Where `tipdrake run` listens for the tilt stream, and what counts as fresh. Loads
    with pydrake's yaml_load_typed (this module keeps real annotations for that reason)."""

    address: str = "127.0.0.1"  # the PC's address ("0.0.0.0": all interfaces)
    port: int = 6600
    period_s: float = 0.004  # how often the diagram samples the newest frame
    first_frame_timeout_s: float = 2.0  # the dry-run check waits this long for a fresh frame
    fresh_s: float = 0.1  # the dry-run check wants a visible frame younger than this


@dataclass(frozen=True)
class TiltReceiverCounts:
    datagrams: int
    malformed: int
    sequence: SequenceCounts


class UdpTiltReceiver:
    """Binds the tilt port and keeps the newest in-order frame, from a daemon thread."""

    def __init__(self, address: str = "127.0.0.1", port: int = 6600):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((address, int(port)))
        except OSError as e:
            self._sock.close()
            raise OSError(f"tilt: cannot listen on {address}:{port}: {e}") from e
        self._sock.settimeout(0.01)
        self._lock = threading.Lock()
        self._new_frame = threading.Condition(self._lock)
        self._sequence = SequenceTracker()
        self._newest: tuple[TiltFrame, float] | None = None  # (frame, monotonic arrival)
        self._datagrams = 0
        self._malformed = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tilt-receiver", daemon=True)
        self._thread.start()

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def newest(self) -> tuple[TiltFrame, float] | None:
        """(frame, arrival time on time.monotonic()) of the newest frame, None before any."""
        with self._lock:
            return self._newest

    def frame_age(self, now: float | None = None) -> float:
        """Age (s) of the newest frame now: its age when sent plus time since arrival."""
        newest = self.newest()
        if newest is None:
            return math.inf
        frame, arrival = newest
        return frame.age_s + ((time.monotonic() if now is None else now) - arrival)

    def wait_for_frame(self, timeout_s: float) -> TiltFrame | None:
        """Block until a frame has arrived (or the timeout passed)."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while self._newest is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._new_frame.wait(remaining)
            return self._newest[0]

    def counts(self) -> TiltReceiverCounts:
        with self._lock:
            return TiltReceiverCounts(
                self._datagrams, self._malformed, SequenceCounts(**vars(self._sequence.counts))
            )

    def close(self) -> None:
        """Stop the thread and release the port (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._sock.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self._sock.recvfrom(256)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue  # e.g. an ICMP error queued on the socket: keep listening
            self._handle(data, time.monotonic())

    def _handle(self, data: bytes, arrival: float) -> None:
        with self._lock:
            self._datagrams += 1
            try:
                frame = decode_tilt(data)
            except TiltDecodeError:
                self._malformed += 1
                return
            if self._sequence.is_fresh(self._sequence.classify(frame.seq)):
                self._newest = (frame, arrival)
                self._new_frame.notify_all()


# -- Drake system -----------------------------------------------------------------------------

# discrete state: theta, visible, t_good (context time of the last visible frame's capture),
# seq of the last frame used (-1: none)
_THETA, _VISIBLE, _T_GOOD, _SEQ = range(4)


class UdpTiltSource(LeafSystem):
    """outputs `theta` (rad), `tag_visible` (1/0), `tilt_age` (s): as TagTilt/TruthTilt.

    Every `period_s` it takes the receiver's newest frame if it is a new one. theta holds the
    last visible value (0 before any); tag_visible is that of the newest frame; tilt_age is
    the context time since the last visible frame was captured (its age on arrival is
    subtracted), growing continuously between samples, +inf before the first. The context
    clock is taken as the wall clock, which holds in a real-time run: this system is for
    `tipdrake run`, not for simulation.
    """

    def __init__(self, receiver: UdpTiltReceiver, period_s: float = 0.004, time_scale: float = 1.0):
        """time_scale: diagram seconds per wall second (1 except in slowed loopback tests);
        converts the frames' wall-clock age into diagram time."""
        super().__init__()
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        self._receiver = receiver
        self._time_scale = time_scale
        self._state_index = self.DeclareDiscreteState(np.array([0.0, 0.0, -np.inf, -1.0]))
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        state = {self.xd_ticket()}
        self.DeclareVectorOutputPort("theta", BasicVector(1), self._calc(_THETA), state)
        self.DeclareVectorOutputPort("tag_visible", BasicVector(1), self._calc(_VISIBLE), state)
        self.DeclareVectorOutputPort(
            "tilt_age", BasicVector(1), self._calc_age, state | {self.time_ticket()}
        )

    @property
    def receiver(self) -> UdpTiltReceiver:
        return self._receiver

    def _calc(self, index: int):
        def calc(context: Context, output: BasicVector) -> None:
            output.SetAtIndex(0, context.get_discrete_state(self._state_index).get_value()[index])

        return calc

    def _calc_age(self, context: Context, output: BasicVector) -> None:
        t_good = context.get_discrete_state(self._state_index).get_value()[_T_GOOD]
        output.SetAtIndex(0, context.get_time() - t_good)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        x = context.get_discrete_state(self._state_index).get_value().copy()
        newest = self._receiver.newest()
        if newest is not None and newest[0].seq != x[_SEQ]:
            frame, arrival = newest
            x[_SEQ] = frame.seq
            x[_VISIBLE] = 1.0 if frame.visible else 0.0
            if frame.visible:
                x[_THETA] = frame.theta
                age = frame.age_s + time.monotonic() - arrival  # wall seconds
                x[_T_GOOD] = context.get_time() - age * self._time_scale
        discrete_state.set_value(self._state_index, x)
