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
- The IRB120's servo leaves no steady-state error: at rest its feedback equals its
  reference. The station's in-plant PD does not: the tool's weight sags the wrist by up to
  ~2e-4 rad. EgmSession holds the robot at its feedback position, so a sagging rig would
  step back and forth by the sag at every hold and release, a jolt that shows up in the F/T
  reading (and lands in the PC's tare). The rig therefore measures the sag at q0 while
  settling and adds it to every reference.
- Two locks: one serialises the simulator; the other guards the latest published reading,
  so the Net F/T thread (500 Hz) never waits for a simulation step to finish.
- Real time is the caller's job (the emulator's cycle timer); the rig records how long each
  step took so callers can see whether the simulation keeps up (`timing()`).
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from tipdrake.station import MakeStation, ResolveScenario, Scenario

_TIMING_WINDOW = 10_000  # step durations kept for the percentiles (40 s at 4 ms)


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

    def __init__(self, scenario: Scenario, settle_s: float = 0.5):
        """Builds the station and holds the arm at the scenario's q0 for 2 x `settle_s` of
        simulated time before anyone sees it: first to measure the sag under the tool's
        weight, then, with the sag compensated, to let that correction settle. Each
        transient lasts about 0.3 s and moves the sensor reading by up to 0.6 N; it would
        otherwise land in the PC's tare. (Also, the station's sensor reads zero before its
        first sample.)"""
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
        self._sim_lock = threading.Lock()
        self._reading_lock = threading.Lock()
        self._closed = False
        self._timer = _StepTimer()
        self._sag = self._settle(settle_s)  # added to every reference (module docstring)
        self._reading = self._read_outputs()

    # JointModel -----------------------------------------------------------------------------

    def position(self) -> np.ndarray:
        """Measured joints (rad) after the last step."""
        return self.latest().q.copy()

    def step(self, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> np.ndarray:
        """Advance the station by dt (s) while ramping its position input from the previous
        reference to q_ref (rad); return the measured joints.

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
            substeps = max(1, round(dt / self._plant_step))
            t0 = self._context.get_time()
            q_from = self._q_ref
            for k in range(1, substeps + 1):
                fraction = k / substeps
                q = q_from + fraction * (q_ref - q_from) + self._sag
                self._position_input.FixValue(self._context, q)
                self._simulator.AdvanceTo(t0 + fraction * dt)
            self._q_ref = q_ref
            reading = self._read_outputs()
        with self._reading_lock:
            self._reading = reading
            self._timer.record(time.perf_counter() - start, dt)
        return reading.q.copy()

    # Net F/T emulator -----------------------------------------------------------------------

    def wrench_source(self, t: float) -> np.ndarray:
        """The raw (untared) sensor reading after the last step: [tx, ty, tz, fx, fy, fz] in
        N m and N, sensor frame, as NetFtEmulator expects. `t` (the emulator's clock) is
        ignored: the reading belongs to the plant's clock, which the EGM emulator drives."""
        del t
        return self.latest().wrench.copy()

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

    def _settle(self, settle_s: float) -> np.ndarray:
        """Hold q0, measure the sag, hold q0 + sag; returns the sag (rad)."""
        self._position_input.FixValue(self._context, self._q_ref)
        self._simulator.Initialize()
        self._simulator.AdvanceTo(settle_s)
        sag = self._q_ref - self._outputs["irb120.position_measured"].Eval(self._context)
        self._position_input.FixValue(self._context, self._q_ref + sag)
        self._simulator.AdvanceTo(2 * settle_s)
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
