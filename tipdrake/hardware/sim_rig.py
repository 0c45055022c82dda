"""SimulatedRig: the Drake simulation station standing in for the real IRB120 and Net F/T.

For a dry run of the real-arm path on one machine: the robot-side EGM emulator moves this
rig's simulated arm (it implements the `JointModel` interface, joint_model.py) and the Net F/T
emulator streams its sensor reading (`wrench_source`), so `tipdrake run` talks over UDP to a
"robot" whose physics is the same station the pure-sim runs use.

Why it is built this way:
- The station (tipdrake.station.MakeStation) is advanced by `step` in the EGM emulator's
  thread, one robot cycle (4 ms) at a time. The reference is ramped linearly over the cycle,
  one plant step at a time, as the robot controller interpolates between EGM targets: a
  4 ms staircase would reach the station's position interpolator as a 1 ms velocity spike
  every cycle and shake the tool, and the tool's inertia is in the F/T reading.
- The sensor reading is the station's own simulated sensor with its tare held off: the raw
  weld wrench plus the scenario's noise model (set the scenario's noise to zero for an exact
  reading). It is untared, like a real sensor's stream; the hardware NetFtSensor tares it.
  `wrench_source` (what the Net F/T emulator streams) draws the white noise afresh for every
  record, from the same noise model: a real sensor's noise does not wait for the robot, and
  a noise sample held over a slow rig step (up to MAX_CATCH_UP_S) would pass the
  estimator's force filter unaveraged and look like a touch.
- The IRB120's servo leaves no steady-state error: at rest its feedback equals its
  reference. The station's in-plant PD does not: the tool's weight sags the wrist by up to
  ~2e-4 rad. EgmSession's first command is the robot's feedback position, so a sagging rig
  would be sent its own sag and step down by it, a jolt that shows up in the F/T reading
  (and lands in the PC's tare). The rig therefore measures the sag at q0 while settling and
  adds it to every reference.
- Two locks: one serialises the simulator; the other guards the latest published reading,
  so the Net F/T thread (500 Hz) never waits for a simulation step to finish.
- Real time is the caller's job (the emulator's cycle timer); the rig records how long each
  step took so callers can see whether the simulation keeps up (`timing()`).
- A real robot never stalls; this rig does (a slow step, a busy machine). With
  `realtime=True` (what `egm-sim --plant drake` uses) a step advances the plant by the wall
  time since the previous one (at least dt, at most MAX_CATCH_UP_S), so after a stall the
  plant catches up and the reference, which the PC kept moving meanwhile, is ramped over the
  time it really took. Without it the whole stalled motion lands in one 4 ms ramp: a jerk
  that the tool's inertia turns into a newton-sized F/T spike, which the estimator takes for
  contact. A gap longer than MAX_PAUSE_S (motors off, a debugger) is a pause, not a stall,
  and is not caught up. Every AdvanceTo goes to an exact multiple of the plant time step
  (`_advance_one_plant_step` says why). `time_scale` < 1 runs the plant slower than the
  wall clock (0.5: half speed) for loopback tests on a machine too busy to simulate in real
  time; the PC side must then run its diagram at the same rate (the scenario's hardware.time_scale).
- The PC and the robot run on separate clocks, so the targets the robot picks up advance
  unevenly (one cycle none, the next two cycles' worth); a real IRB120 smooths that with its
  EGM reference filter (RAPID's \\LpFilter) and its servo bandwidth. The station's in-plant
  PD is far stiffer, so `reference_filter_s` (egm-sim: 10 ms) passes the ramped reference
  through two cascaded first-order filters, one plant step at a time, before the station.
- The tilt the PC needs (a camera's job on the real rig) comes from `RigTiltStream`: frames
  of the object's tilt about the pivot axis at the camera rate of PLANT time, with the
  DESIGN.md tag noise, handed to a publisher (UdpTiltSender in `egm-sim --tilt-port`). It is
  driven by the rig's steps (`add_step_listener`), so when the rig falls behind real time
  the frames slow down with the physics they show, as a camera watching a slow robot would
  not, but as the F/T and joint streams of this rig do: all three stay mutually consistent.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from tipdrake.noise import TiltNoiseConfig, WrenchNoise
from tipdrake.station import GetTippingSetup, MakeStation, ResolveScenario, Scenario
from tipdrake.vision.tilt import theta_about_axis

_TIMING_WINDOW = 10_000  # step durations kept for the percentiles (40 s at 4 ms)
MAX_CATCH_UP_S = 0.02  # s of plant time one real-time step may cover after a stall
MAX_PAUSE_S = 0.25  # s: a longer gap between steps is a pause and is not caught up


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly
class RigReading:
    """What the rig looked like at the end of its last step (SI, W and sensor frames)."""

    sim_time: float  # s, the station's clock
    q: np.ndarray  # (6,) rad, irb120.position_measured
    wrench: np.ndarray  # (6,) torque then force, sensor frame: raw + scenario noise, untared
    wrench_true: np.ndarray  # (6,) the same without noise (cheat)
    X_WO: RigidTransform  # the object's pose (cheat)


@dataclass(frozen=True)
class RigTiming:
    """Wall-clock cost of the steps so far; a step that took longer than its dt overran."""

    steps: int
    sim_time_advanced: float  # s of simulated time the steps covered
    compute_time: float  # s of wall time spent inside step()
    mean_step: float  # s
    p99_step: float  # s, over the last _TIMING_WINDOW steps
    max_step: float  # s
    overruns: int

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per second of compute: > 1 means the rig keeps real time."""
        return self.sim_time_advanced / self.compute_time if self.compute_time > 0 else 0.0


class _StepTimer:
    """Accumulates step durations (not thread-safe: the rig calls it under its lock)."""

    def __init__(self):
        self._recent: collections.deque[float] = collections.deque(maxlen=_TIMING_WINDOW)
        self._steps = 0
        self._overruns = 0
        self._compute = 0.0
        self._simulated = 0.0
        self._max = 0.0

    def record(self, duration: float, dt: float) -> None:
        self._recent.append(duration)
        self._steps += 1
        self._overruns += duration > dt
        self._compute += duration
        self._simulated += dt
        self._max = max(self._max, duration)

    def summary(self) -> RigTiming:
        return RigTiming(
            steps=self._steps,
            sim_time_advanced=self._simulated,
            compute_time=self._compute,
            mean_step=self._compute / self._steps if self._steps else 0.0,
            p99_step=float(np.percentile(self._recent, 99)) if self._recent else 0.0,
            max_step=self._max,
            overruns=self._overruns,
        )


class SimulatedRig:
    """A `JointModel` over the simulation station, with the F/T reading as a wrench source.

    Thread-safe: `step` (EGM emulator thread) and `wrench_source` / `position` / `latest`
    (any thread) may be called concurrently. Call `close()` (or use it as a context manager)
    after stopping the emulators that call it.
    """

    def __init__(
        self,
        scenario: Scenario,
        settle_s: float = 0.5,
        realtime: bool = False,
        reference_filter_s: float = 0.0,
        time_scale: float = 1.0,
    ):
        """Builds the station and holds the arm at the scenario's q0 for 2 x `settle_s` of
        simulated time before anyone sees it: first to measure the sag under the tool's
        weight, then, with the sag compensated, to let that correction settle. Each
        transient lasts about 0.3 s and moves the sensor reading by up to 0.6 N; it would
        otherwise land in the PC's tare. (Also, the station's sensor reads zero before its
        first sample.) realtime: keep the plant clock on the wall clock (times time_scale);
        reference_filter_s: the time constant of each of the two reference filters, 0 =
        none (module docstring)."""
        self.scenario = ResolveScenario(scenario)
        self._diagram = MakeStation(self.scenario)
        self._simulator = Simulator(self._diagram)
        self._context = self._simulator.get_mutable_context()
        self._position_input = self._diagram.GetInputPort("irb120.position")
        self._diagram.GetInputPort("ft_sensor.tare").FixValue(self._context, [0.0])
        self._outputs = {
            name: self._diagram.GetOutputPort(name)
            for name in (
                "irb120.position_measured",
                "ft_sensor.wrench",
                "ft_sensor.wrench_true",
                "object.pose",
            )
        }
        self._plant_step = self.scenario.plant.time_step
        self._q_ref = np.asarray(self.scenario.q0, dtype=float)
        if reference_filter_s < 0:
            raise ValueError(f"reference_filter_s must be >= 0, got {reference_filter_s}")
        self._filter_gain = (
            1.0 - math.exp(-self._plant_step / reference_filter_s) if reference_filter_s else 1.0
        )
        self._filtered = np.tile(self._q_ref, (2, 1))  # the two filter stages' outputs
        self._sim_lock = threading.Lock()
        self._reading_lock = threading.Lock()
        self._closed = False
        self._timer = _StepTimer()
        self._listeners: list[Callable[[RigReading], None]] = []
        cfg = self.scenario.ft_sensor
        # The stream's own noise (module docstring); only the Net F/T thread draws from it.
        self._stream_noise = WrenchNoise(cfg.noise_config(), np.random.default_rng(cfg.seed))
        if not 0.0 < time_scale <= 1.0:
            raise ValueError(f"time_scale must be in (0, 1], got {time_scale}")
        if time_scale != 1.0 and not realtime:
            raise ValueError("time_scale needs realtime=True")
        self._realtime = realtime
        self._time_scale = time_scale
        self._wall_anchor: tuple[float, float] | None = None  # (wall, plant) time at a step
        self._plant_steps = 0  # plant steps taken: the clock is this x time_step, exactly
        self._sag = self._settle(settle_s)  # added to every reference (module docstring)
        self._reading = self._read_outputs()

    # JointModel -----------------------------------------------------------------------------

    def position(self) -> np.ndarray:
        """Measured joints (rad) after the last step."""
        return self.latest().q.copy()

    def step(self, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> np.ndarray:
        """Advance the station by dt (s; in real-time mode by the wall time owed, see the
        module docstring) while ramping its position input from the previous reference to
        q_ref (rad); return the measured joints.

        qd_ref is not used: the station takes positions only and derives the desired
        velocity from the ramp (EgmSession always sends a zero speedRef anyway). A
        non-finite q_ref raises ValueError, as the controller stops on one.
        """
        del qd_ref
        start = time.perf_counter()
        q_ref = np.asarray(q_ref, dtype=float).reshape(6)
        if not np.all(np.isfinite(q_ref)):
            raise ValueError(f"non-finite joint reference {q_ref}")
        with self._sim_lock:
            if self._closed:
                raise RuntimeError("SimulatedRig is closed")
            t0 = self._context.get_time()
            # Whole plant steps: an input change between the plant's sample instants would
            # reach its position interpolator as a one-step velocity spike (a jolt in the F/T).
            substeps = max(1, round(self._advance_for(dt, t0) / self._plant_step))
            q_from = self._q_ref
            for k in range(1, substeps + 1):
                q = self._filter(q_from + (k / substeps) * (q_ref - q_from)) + self._sag
                self._position_input.FixValue(self._context, q)
                self._advance_one_plant_step()
            self._q_ref = q_ref
            reading = self._read_outputs()
        with self._reading_lock:
            self._reading = reading
            self._timer.record(time.perf_counter() - start, substeps * self._plant_step)
            listeners = tuple(self._listeners)
        for listener in listeners:
            listener(reading)
        return reading.q.copy()

    def add_step_listener(self, listener: Callable[[RigReading], None]) -> None:
        """Call `listener(reading)` after every step, in the stepping thread (keep it short:
        it delays the next robot cycle)."""
        with self._reading_lock:
            self._listeners.append(listener)

    # Net F/T emulator -----------------------------------------------------------------------

    def wrench_source(self, t: float) -> np.ndarray:
        """A raw (untared) sensor record: [tx, ty, tz, fx, fy, fz] in N m and N, sensor
        frame, as NetFtEmulator expects: the noiseless weld wrench after the last step plus
        the scenario's noise model, its white noise drawn afresh for each call, its drift at
        the PLANT's time (the emulator's clock `t` is ignored: with time_scale < 1 it would
        drift faster than the physics it measures). Call it from one thread (the Net F/T
        emulator's)."""
        del t
        reading = self.latest()
        return reading.wrench_true + self._stream_noise.sample(reading.sim_time)

    # Inspection (tests, status lines) -------------------------------------------------------

    def latest(self) -> RigReading:
        """The reading published by the last step (its arrays are read-only)."""
        with self._reading_lock:
            return self._reading

    def object_pose(self) -> RigidTransform:
        """X_WO after the last step (cheat: for tests and ground truth only)."""
        return self.latest().X_WO

    def timing(self) -> RigTiming:
        with self._reading_lock:
            return self._timer.summary()

    # Lifecycle ------------------------------------------------------------------------------

    def close(self) -> None:
        """Release the simulator (waits for a step in progress); later steps raise.
        The last reading stays available. Safe to call twice."""
        with self._sim_lock:
            self._closed = True
            self._simulator = None
            self._context = None

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # Internals ------------------------------------------------------------------------------

    def _filter(self, q: np.ndarray) -> np.ndarray:
        """One plant step of the two cascaded first-order reference filters."""
        self._filtered[0] += self._filter_gain * (q - self._filtered[0])
        self._filtered[1] += self._filter_gain * (self._filtered[0] - self._filtered[1])
        return self._filtered[1].copy()

    def _advance_for(self, dt: float, plant_time: float) -> float:
        """Plant time (s) this step covers: dt, or in real-time mode what the plant owes the
        wall clock since the anchor (>= dt, <= MAX_CATCH_UP_S; re-anchored after a pause)."""
        if not self._realtime:
            return dt
        nominal = dt * self._time_scale
        now = time.monotonic()
        if self._wall_anchor is None:
            self._wall_anchor = (now - dt, plant_time)
        wall0, plant0 = self._wall_anchor
        behind = (now - wall0) * self._time_scale - (plant_time - plant0)
        if behind > MAX_PAUSE_S:
            self._wall_anchor = (now - dt, plant_time)
            return nominal
        return min(max(behind, nominal), max(nominal, MAX_CATCH_UP_S))

    def _advance_one_plant_step(self) -> None:
        """AdvanceTo the next plant sample instant, computed as (whole steps) x time_step.

        Why not t0 + dt: the sum drifts off the samples' grid by a few ulps over thousands of
        steps. The station's samplers (plant, position interpolator, F/T) fire at
        k x period; an AdvanceTo that ends just PAST such an instant handles that sample
        with the input of the step just finished, one that ends on or just before it, with
        the next step's input. Where the drift changes sign the station skips or repeats
        one reference sample: a desired-velocity jump that held the wrist F/T off by
        0.4-1.8 N for up to 80 ms (measured: a false contact during the approach in 2 of
        16 loopback trials). Exact grid times keep every sample on the same side."""
        self._plant_steps += 1
        self._simulator.AdvanceTo(self._plant_steps * self._plant_step)

    def _settle(self, settle_s: float) -> np.ndarray:
        """Hold q0, measure the sag, hold q0 + sag; returns the sag (rad)."""
        self._position_input.FixValue(self._context, self._q_ref)
        self._simulator.Initialize()
        steps = max(1, round(settle_s / self._plant_step))
        for _ in range(steps):
            self._advance_one_plant_step()
        sag = self._q_ref - self._outputs["irb120.position_measured"].Eval(self._context)
        self._position_input.FixValue(self._context, self._q_ref + sag)
        for _ in range(steps):
            self._advance_one_plant_step()
        return sag

    def _read_outputs(self) -> RigReading:
        context, out = self._context, self._outputs
        arrays = [
            np.array(out[name].Eval(context))
            for name in ("irb120.position_measured", "ft_sensor.wrench", "ft_sensor.wrench_true")
        ]
        for array in arrays:
            array.setflags(write=False)
        q, wrench, wrench_true = arrays
        return RigReading(
            sim_time=context.get_time(),
            q=q,
            wrench=wrench,
            wrench_true=wrench_true,
            X_WO=RigidTransform(out["object.pose"].Eval(context)),
        )


class RigTiltStream:
    """The rig's tag tracker: the object's tilt about the pivot axis, as frames.

    Every 1/noise.rate_hz of plant time (at the first step that reaches it, so within one
    robot cycle) it calls `publish(theta, visible)` with theta = the true tilt relative to
    the rest pose at construction + a zero offset drawn once + white noise, or
    (nan, False) for a dropped frame: the DESIGN.md tag noise, drawn as TruthTilt draws it
    (same order from the same seed). The frame is of the plant's current state, so its age
    when published is ~0; noise.latency_s is not applied, as TruthTilt does not.
    """

    def __init__(
        self,
        rig: SimulatedRig,
        publish: Callable[[float, bool], None],
        noise: TiltNoiseConfig | None = None,
        seed: int = 1,
    ):
        self._noise = noise or TiltNoiseConfig()
        if not self._noise.rate_hz > 0:
            raise ValueError(f"tilt rate_hz must be positive, got {self._noise.rate_hz}")
        self._publish = publish
        self._axis = np.asarray(GetTippingSetup(rig.scenario).pivot_axis_W, dtype=float)
        first = rig.latest()
        self._rest = first.X_WO.rotation().ToQuaternion().wxyz()
        self._rng = np.random.default_rng(seed)
        zero = self._noise.zero_offset_deg
        self.zero_offset = math.radians(self._rng.uniform(-zero, zero))
        self._period = 1.0 / self._noise.rate_hz
        self._next_frame = first.sim_time
        self.frames = 0
        self.dropped = 0
        rig.add_step_listener(self._on_step)

    def theta_true(self, reading: RigReading) -> float:
        """The noiseless tilt (rad) of a reading, relative to the rest pose."""
        quat = reading.X_WO.rotation().ToQuaternion().wxyz()
        return float(theta_about_axis(quat[None, :], self._axis, self._rest)[0])

    def _on_step(self, reading: RigReading) -> None:
        if reading.sim_time + 1e-9 < self._next_frame:
            return
        while self._next_frame <= reading.sim_time + 1e-9:
            self._next_frame += self._period
        self.frames += 1
        if self._rng.random() < self._noise.drop_prob:
            self.dropped += 1
            self._publish(math.nan, False)
            return
        sd = math.radians(self._noise.sd_deg)
        theta = self.theta_true(reading) + self.zero_offset + sd * self._rng.standard_normal()
        self._publish(theta, True)
