"""ProcessCamera: camera0 rendered in a worker process, overlapping the physics on another core.

Why a process: VTK over EGL renders only on the thread that made its context current, so
Drake's RgbdSensorAsync (a render thread) fails here with `eglMakeCurrent: 12290`, and the
inline RgbdSensor renders on the simulation's own thread (about 21 ms per 640x480 frame on
this machine, 0.63 s of CPU per simulated second at 30 fps). A worker process owns its own
VTK/EGL context, so the render of frame k runs while the simulation advances towards the
frame's output time.

Timing, as RgbdSensorAsync's: frame i is captured at t_i = capture_offset + i / rate_hz and
appears on `rgb_image` at t_i + output_delay (the camera's latency), with `image_time` = t_i;
before the first output the image is empty (zero-sized) and `image_time` is NaN.

Determinism: the captured plant positions live in the Context (discrete state) and the image
is a pure function of them. At the output event the system blocks until the worker has
rendered that very state, so results do not depend on machine load; a worker that is late
beyond `frame_timeout_s`, or dies, raises a RuntimeError naming the camera, never hangs.

Lifecycle: the worker is a fresh Python interpreter (never a fork: a forked VTK/EGL state is
unusable), started when the system is built, so its start-up (imports, scene, first render)
overlaps with building the rest of the diagram and is paid once per station. It ends on
`close()`, when the system is garbage-collected, at interpreter exit (weakref.finalize),
or by itself when the parent dies (its end of the pipe closes). `CloseProcessCameras(diagram)`
closes every ProcessCamera inside a diagram. It is started with subprocess rather than
multiprocessing's "spawn" so that the user's `__main__` is not re-imported in it: scripts
need no `if __name__ == "__main__":` guard.
"""

from __future__ import annotations

import math
import multiprocessing
import subprocess
import sys
import time
import weakref
from dataclasses import dataclass
from multiprocessing import shared_memory
from multiprocessing.connection import Connection, wait

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    Diagram,
    DiscreteValues,
    LeafSystem,
    State,
)
from pydrake.systems.sensors import ImageRgba8U

CHANNELS = 4  # RGBA


@dataclass
class WorkerStats:
    """Where a ProcessCamera's time goes (for benchmarks): frames rendered, the worker's CPU
    seconds rendering them, the worker's start-up wall time (imports, scene, first render),
    and the wall seconds the simulation was blocked waiting for the worker (start-up and
    late frames): zero blocking means rendering was fully hidden behind the simulation."""

    frames: int = 0
    render_cpu_s: float = 0.0
    startup_wall_s: float = math.nan
    blocked_wall_s: float = 0.0


# The worker interpreter's entry point (tipdrake.systems.camera_worker builds the scene with
# tipdrake.station, which imports this module: by name, so that no import cycle forms).
_WORKER_COMMAND = "from tipdrake.systems.camera_worker import worker_main; worker_main()"


def _shutdown(process: subprocess.Popen, conn: Connection, shm) -> None:
    """Stop the worker (politely, then by force) and free the shared memory. No self: this
    runs from weakref.finalize, which must not keep the system alive."""
    try:
        conn.send(("stop",))
    except (OSError, ValueError):
        pass
    for stop in (None, process.terminate, process.kill):
        if stop is not None:
            stop()
        try:
            process.wait(timeout=2.0)
            break
        except subprocess.TimeoutExpired:
            continue
    conn.close()
    shm.close()
    shm.unlink()


class _Worker:
    """The parent's handle on one render process: one request in flight at a time, and a
    small cache of finished images keyed by the exact bytes of the positions rendered."""

    _CACHE = 4

    def __init__(self, name: str, scenario_yaml: str, width: int, height: int):
        self.name = name
        self._shape = (height, width, CHANNELS)
        self._shm = shared_memory.SharedMemory(create=True, size=int(np.prod(self._shape)))
        self._image = np.ndarray(self._shape, dtype=np.uint8, buffer=self._shm.buf)
        # A fresh interpreter (never a fork of one that may hold VTK/EGL state), started by
        # subprocess rather than multiprocessing's spawn so that the user's __main__ module
        # is not re-imported in the worker (scripts need no `if __name__` guard).
        self._conn, child = multiprocessing.Pipe()
        self.process = subprocess.Popen(
            [sys.executable, "-c", _WORKER_COMMAND, str(child.fileno())],
            pass_fds=(child.fileno(),),
            stdin=subprocess.DEVNULL,
        )
        child.close()
        self._conn.send(("scene", scenario_yaml, self._shm.name))
        self._ready = False
        self._in_flight: bytes | None = None
        self._done: dict[bytes, np.ndarray] = {}
        self.stats = WorkerStats()
        self.finalizer = weakref.finalize(self, _shutdown, self.process, self._conn, self._shm)

    def _receive(self, timeout_s: float, waiting_for: str):
        """The worker's next message, or a RuntimeError if it dies or stays silent. A dead
        worker closes its end of the pipe, so a crash is seen at once, not at the timeout."""
        if not self.finalizer.alive:
            raise RuntimeError(f"{self.name}: the camera worker was closed")
        if not wait([self._conn], timeout=timeout_s):
            raise RuntimeError(
                f"{self.name}: the render worker (pid {self.process.pid}) gave no "
                f"{waiting_for} within {timeout_s:g} s"
            )
        try:
            message = self._conn.recv()
        except (EOFError, OSError):
            try:
                code = self.process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                code = None
            raise RuntimeError(
                f"{self.name}: the render worker (pid {self.process.pid}) died "
                f"(exit code {code}) while this camera waited for {waiting_for}"
            ) from None
        if message[0] == "error":
            raise RuntimeError(f"{self.name}: the render worker failed:\n{message[1]}")
        return message

    def wait_ready(self, timeout_s: float) -> None:
        if not self._ready:
            wall = time.perf_counter()
            _, self.stats.startup_wall_s = self._receive(
                timeout_s, "start-up (scene built, first render)"
            )
            self.stats.blocked_wall_s += time.perf_counter() - wall
            self._ready = True

    def _collect(self, timeout_s: float) -> None:
        wall = time.perf_counter()
        _, key, cpu_s = self._receive(timeout_s, "frame")
        self.stats.blocked_wall_s += time.perf_counter() - wall
        if key != self._in_flight:
            raise RuntimeError(f"{self.name}: the render worker answered an unknown request")
        while len(self._done) >= self._CACHE:
            self._done.pop(next(iter(self._done)))
        self._done[key] = self._image.copy()
        self._in_flight = None
        self.stats.frames += 1
        self.stats.render_cpu_s += cpu_s

    def request(self, q: np.ndarray, timeout_s: float) -> None:
        """Start rendering q (returns at once unless an earlier frame is still rendering)."""
        key = q.tobytes()
        if key in self._done or key == self._in_flight:
            return
        if self._in_flight is not None:
            self._collect(timeout_s)
        try:
            self._conn.send(("render", key, q))
        except (OSError, ValueError) as e:
            raise RuntimeError(f"{self.name}: cannot reach the render worker ({e})") from None
        self._in_flight = key

    def result(self, q: np.ndarray, timeout_s: float) -> np.ndarray:
        """The image of q, rendering it now if it was never requested (e.g. a state that was
        set by hand or a cloned context)."""
        key = q.tobytes()
        if key not in self._done:
            self.request(q, timeout_s)
            if key not in self._done:
                self._collect(timeout_s)
        return self._done[key]


class ProcessCamera(LeafSystem):
    """A colour camera whose frames are rendered by a worker process (module docstring).

    scene_yaml: the station's RESOLVED Scenario (tipdrake.station.ResolveScenario), camera
    block included, as pydrake.common.yaml dumps it; the worker builds its scene from it.
    width, height: its camera's image size. Input `plant_state` is the plant's full state
    [q; v] (its first num_positions entries are used). Outputs `rgb_image` (ImageRgba8U,
    width x height) and `image_time` (1, s).
    """

    def __init__(
        self,
        scene_yaml: str,
        width: int,
        height: int,
        num_positions: int,
        num_velocities: int,
        *,
        rate_hz: float,
        output_delay: float,
        capture_offset: float = 0.0,
        name: str = "camera0",
        startup_timeout_s: float = 120.0,
        frame_timeout_s: float = 30.0,
    ):
        super().__init__()
        if not rate_hz > 0 or not math.isfinite(rate_hz):
            raise ValueError(f"{name}: rate_hz must be positive, got {rate_hz}")
        period = 1.0 / rate_hz
        if not 0.0 < output_delay < period:
            raise ValueError(
                f"{name}: output_delay must be in (0, 1/rate_hz = {period:.4f}) s, "
                f"got {output_delay}"
            )
        if not capture_offset >= 0.0:
            raise ValueError(f"{name}: capture_offset must be >= 0, got {capture_offset}")
        self._nq = int(num_positions)
        self._startup_timeout_s = float(startup_timeout_s)
        self._frame_timeout_s = float(frame_timeout_s)
        self._worker = _Worker(name, scene_yaml, width, height)

        self.DeclareVectorInputPort("plant_state", num_positions + num_velocities)
        # [capture time, q]: the state the pending frame shows, NaN before the first capture.
        self._capture = self.DeclareDiscreteState(np.full(1 + self._nq, np.nan))
        self._time = self.DeclareDiscreteState(np.array([np.nan]))
        self._image = self.DeclareAbstractState(AbstractValue.Make(ImageRgba8U(0, 0)))
        # Unrestricted updates, as the inline camera's ZeroOrderHold of images and the plant's
        # step with sampled output ports: events of one kind at one instant all read the
        # state from before it, so the capture sees the same plant state the hold would.
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, capture_offset, self._on_capture)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period, capture_offset + output_delay, self._on_output
        )
        self.DeclareStateOutputPort("rgb_image", self._image)
        self.DeclareStateOutputPort("image_time", self._time)

    @property
    def process(self) -> subprocess.Popen:
        """The worker process (for tests and diagnostics)."""
        return self._worker.process

    @property
    def stats(self) -> WorkerStats:
        """Frames rendered so far, their CPU cost in the worker, time spent blocked."""
        return self._worker.stats

    def close(self) -> None:
        """Stop the worker now; the system cannot render afterwards."""
        self._worker.finalizer()

    def _on_capture(self, context: Context, state: State) -> None:
        q = np.array(self.get_input_port().Eval(context)[: self._nq], dtype=float)
        self._worker.wait_ready(self._startup_timeout_s)
        self._worker.request(q, self._frame_timeout_s)
        state.get_mutable_discrete_state(self._capture).SetFromVector(
            np.concatenate([[context.get_time()], q])
        )

    def _on_output(self, context: Context, state: State) -> None:
        capture = context.get_discrete_state(self._capture).get_value()
        if not math.isfinite(capture[0]):
            return  # no frame captured since the state was (re)initialised
        self._worker.wait_ready(self._startup_timeout_s)
        pixels = self._worker.result(np.array(capture[1:]), self._frame_timeout_s)
        image = ImageRgba8U(pixels.shape[1], pixels.shape[0])
        image.mutable_data[...] = pixels
        state.get_mutable_abstract_state(self._image).set_value(image)
        state.get_mutable_discrete_state(self._time).SetFromVector([capture[0]])


class CaptureTime(LeafSystem):
    """`image_time` of the inline camera, on ProcessCamera's schedule: at t_i it latches t_i,
    and publishes it at t_i + output_delay (at once when output_delay is 0); NaN before."""

    def __init__(self, rate_hz: float, output_delay: float = 0.0, capture_offset: float = 0.0):
        super().__init__()
        period = 1.0 / rate_hz
        if not 0.0 <= output_delay < period:
            raise ValueError(f"output_delay must be in [0, 1/rate_hz), got {output_delay}")
        self._delayed = output_delay > 0.0
        # [latched capture time, published image time]
        self._times = self.DeclareDiscreteState(np.full(2, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(period, capture_offset, self._on_capture)
        if self._delayed:
            self.DeclarePeriodicDiscreteUpdateEvent(
                period, capture_offset + output_delay, self._on_output
            )
        self.DeclareVectorOutputPort(
            "image_time",
            BasicVector(1),
            self._calc,
            {self.discrete_state_ticket(self._times)},
        )

    def _on_capture(self, context: Context, discrete_state: DiscreteValues) -> None:
        t = context.get_time()
        published = context.get_discrete_state(self._times).get_value()[1]
        discrete_state.get_mutable_vector(self._times).SetFromVector(
            [t, published if self._delayed else t]
        )

    def _on_output(self, context: Context, discrete_state: DiscreteValues) -> None:
        latched = context.get_discrete_state(self._times).get_value()[0]
        discrete_state.get_mutable_vector(self._times).SetFromVector([latched, latched])

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._times).get_value()[1])


def CloseProcessCameras(system) -> int:
    """Close every ProcessCamera in `system` (a Diagram, searched recursively, or a single
    system); returns how many. Call it when a simulation is done to free the workers at once
    instead of waiting for garbage collection."""
    if isinstance(system, ProcessCamera):
        system.close()
        return 1
    if isinstance(system, Diagram):
        return sum(CloseProcessCameras(child) for child in system.GetSystems())
    return 0
