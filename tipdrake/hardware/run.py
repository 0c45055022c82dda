"""One push-retract trial on the real arm: `tipdrake run --scenario hardware.yaml`.

The diagram is the simulation's (closed_loop.AddExperimentSystems: kinematics, online
estimator, push-retract controller, safety monitor, differential IK) on top of the hardware
station (EGM + Net F/T, tipdrake.hardware.station) and a tilt source: the tilt stream of a
separate vision or motion-capture process (UdpTiltSource) or a camera on this PC
(CameraSource + TagTilt). It runs in real time.

Why the run is shaped like this:
- Nothing moves before a check of every address and state (`check_ready`): the robot is
  streaming, its motors are on, MCI and RAPID run, no EGM fault; the Net F/T record is fresh
  and healthy; the tilt is fresh and the tag visible; the measured joints are within
  q0_tolerance of the scenario's q0. Until the first AdvanceTo the session only answers the
  robot with the position of its first message, at rest, so a refused check has commanded no
  motion. The first failed check is the one-line reason.
- The integrator of differential IK and the command filters start from the MEASURED joints,
  not from q0, so the first command is where the arm is (the controller's start pose is
  q0's, within the tolerance, and is reached during the controller's still settle phase).
- Every fault ends the run stopped and reported: an EGM fault ends the simulation (the
  session then brakes the command to rest and holds it); a Net F/T stream that stays stale, or a
  tilt that is not fresh when the approach begins, is stopped by a watchdog (a Simulator
  monitor) unless the controller is already retracting, which is safe blind; the safety
  monitor's own rules abort into a retract as in simulation; any exception stops the
  simulation. In every case the station is shut down in a `finally` (the EGM command braked
  to rest, Net F/T stream stopped, EGM port closed: the robot times out and RAPID runs
  EGMStop).
- The log and the estimate are collected as in simulation, but without ground truth: the
  sidecar carries a truth only when the scenario states one (`truth:`), and the maximum
  tilt reported is the measured one.
"""

import dataclasses
import math
import re
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus

from tipdrake.closed_loop import (
    AddExperimentSystems,
    TrialConfig,
    check_feasibility,
    collect_outcome,
    loop_json,
    trial_meta,
)
from tipdrake.control.push_logic import Phase
from tipdrake.errors import UsageError
from tipdrake.estimation.estimate import Estimate
from tipdrake.eta import validate_eta
from tipdrake.hardware.config import CameraTiltConfig, HardwareConfig
from tipdrake.hardware.egm_session import EgmFault, EgmTimeoutError
from tipdrake.hardware.netft_driver import NetFtTimeoutError
from tipdrake.hardware.station import (
    EGM_SYSTEM_NAME,
    NETFT_SYSTEM_NAME,
    HardwareStationConfig,
    ShutdownHardwareStation,
)
from tipdrake.hardware.udp_tilt import UdpTiltConfig, UdpTiltReceiver, UdpTiltSource
from tipdrake.station import (
    GetTippingSetup,
    LoadScenario,
    MakeStation,
    ResolveScenario,
    Scenario,
)
from tipdrake.trial import Trial, TrialMeta


def LoadHardwareScenario(filename: str | None = None, data: str | None = None) -> Scenario:
    """A scenario for the real rig, from YAML: the scene as in simulation, the rig under
    `hardware:` (HardwareConfig). UsageError on a malformed file, naming it, and a one-line
    migration note for the retired layout with a `setup:` section."""
    text = Path(filename).read_text() if filename is not None else data or ""
    if re.search(r"^setup:", text, re.MULTILINE):
        source = filename if filename is not None else "hardware scenario data"
        raise UsageError(
            f"{source}: the setup: section is retired: move its fields to the top level and "
            "eta, controller, tilt, safety, truth, tool_mass and the limits under hardware: "
            "(models/scenarios/hardware.yaml)"
        )
    return LoadScenario(filename=filename, data=data)


@dataclass
class HardwareTrialDiagram:
    diagram: Diagram
    station: Diagram
    tilt: object  # UdpTiltSource or TagTilt
    estimator: object
    controller: object
    safety: object
    meta: TrialMeta
    scenario: Scenario  # resolved (q0 filled)
    close_tilt: Callable[[], None]

    @property
    def session(self):
        return self.station.GetSubsystemByName(EGM_SYSTEM_NAME).session

    @property
    def netft(self):
        return self.station.GetSubsystemByName(NETFT_SYSTEM_NAME).driver


def _trial_config(hw: HardwareConfig, scenario: Scenario) -> TrialConfig:
    return TrialConfig(
        scenario=scenario,
        eta=hw.eta,
        controller=hw.controller,
        safety=hw.safety,
        diffik_period_s=hw.egm_period_s,
    )


def _validate(hw: HardwareConfig) -> None:
    try:
        validate_eta(hw.eta, "hardware.eta")
    except ValueError as e:
        raise UsageError(str(e)) from None
    if hw.tool_mass is not None and not (math.isfinite(hw.tool_mass) and hw.tool_mass > 0):
        raise UsageError(f"hardware.tool_mass {hw.tool_mass}: must be a positive mass (kg)")
    if hw.controller not in ("mpc", "constant"):
        raise UsageError(f"hardware.controller {hw.controller!r}: use mpc or constant")
    if not 0.0 < hw.time_scale <= 1.0:
        raise UsageError(f"hardware.time_scale {hw.time_scale}: must be in (0, 1]")
    if hw.time_scale != 1.0 and not hw.egm.address.startswith("127."):
        raise UsageError("hardware.time_scale below 1 is for loopback dry runs only (EGM on 127.x)")
    if isinstance(hw.tilt, CameraTiltConfig):
        if hw.tilt.X_WC is None:
            raise UsageError("hardware.tilt: a camera needs X_WC (the camera's pose in W)")
        if not hw.tilt.calibration:
            raise UsageError("hardware.tilt: a camera needs its calibration yaml")
    try:
        hw.egm.ramp_limits()
    except ValueError as e:
        raise UsageError(f"hardware.egm.{e}") from None
    _check_host("hardware.egm.address", hw.egm.address)
    _check_host("hardware.netft.address", hw.netft.address)
    if isinstance(hw.tilt, UdpTiltConfig):
        _check_host("hardware.tilt.address", hw.tilt.address)


def _check_host(field: str, host: str) -> None:
    """UsageError naming the scenario field and the host when the name does not resolve:
    the resolver's own message names neither, and a typo in a hostname is bad input."""
    try:
        socket.gethostbyname(host)
    except OSError as e:
        raise UsageError(
            f"{field} {host!r}: cannot resolve this host ({e.strerror or e})"
        ) from None


def BuildHardwareTrialDiagram(scenario: Scenario) -> HardwareTrialDiagram:
    """The real-arm trial diagram. Building it opens the EGM and tilt ports (the session
    starts answering the robot, holding it where it is); the caller owns the result and must
    ShutdownHardwareStation(td.station) and td.close_tilt() (run_hardware does)."""
    hw = scenario.hardware
    _validate(hw)
    scenario = ResolveScenario(scenario)
    scenario.ft_sensor = dataclasses.replace(scenario.ft_sensor, rate_hz=1.0 / hw.ft_period_s)
    setup = GetTippingSetup(scenario)
    truth = None if hw.truth is None else {"mass": hw.truth.mass, "z_c": hw.truth.z_c}
    meta = trial_meta(setup, hw.eta, truth, hw.tool_mass)
    builder = DiagramBuilder()
    close_tilt, tilt = _make_tilt(builder, hw, setup)
    try:
        station = builder.AddNamedSystem("station", MakeStation(scenario, hardware=True))
    except BaseException:
        close_tilt()
        raise
    try:
        if isinstance(hw.tilt, CameraTiltConfig):
            builder.Connect(
                builder.GetSubsystemByName("camera0").get_output_port(),
                tilt.GetInputPort("camera0.rgb_image"),
            )
        config = _trial_config(hw, scenario)
        est, ctrl, safety = AddExperimentSystems(
            builder, station, tilt, scenario, setup, meta, config
        )
        diagram = builder.Build()
    except BaseException:
        ShutdownHardwareStation(station)
        close_tilt()
        raise
    diagram.set_name("tipdrake_hardware_trial")
    return HardwareTrialDiagram(
        diagram, station, tilt, est, ctrl, safety, meta, scenario, close_tilt
    )


def _make_tilt(builder: DiagramBuilder, hw: HardwareConfig, setup):
    """(close, tilt system) for the configured tilt source."""
    if isinstance(hw.tilt, UdpTiltConfig):
        receiver = UdpTiltReceiver(hw.tilt.address, hw.tilt.port)
        tilt = builder.AddNamedSystem(
            "tilt", UdpTiltSource(receiver, hw.tilt.period_s, hw.time_scale)
        )
        return receiver.close, tilt
    from tipdrake.hardware.camera_source import CameraSource
    from tipdrake.systems.tag_tilt import TagTilt

    cam = hw.tilt
    source = int(cam.source) if cam.source.isdigit() else cam.source
    camera = builder.AddNamedSystem(
        "camera0", CameraSource(source, cam.calibration, rate_hz=cam.rate_hz)
    )
    tilt = builder.AddNamedSystem(
        "tilt",
        TagTilt(
            camera.intrinsics,
            cam.tag_size,
            tag_id=cam.tag_id,
            axis_W=setup.pivot_axis_W,
            X_WC=cam.X_WC.GetDeterministicValue(),
            rate_hz=cam.rate_hz,
            frame_offset_s=min(1e-3, 0.5 / cam.rate_hz),
        ),
    )
    return camera.close, tilt


# -- the pre-motion check ---------------------------------------------------------------------


@dataclass
class ReadyCheck:
    """What the check saw; `reason` is "" when everything is ready."""

    reason: str
    egm: str  # e.g. "127.0.0.1:6510 <- robot 127.0.0.1:40000, motors ON, MCI RUNNING, ..."
    netft: str
    tilt: str
    joints_error_deg: float  # largest |q_measured - q0| over the joints, deg (nan: unknown)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def check_ready(td: HardwareTrialDiagram, hw: HardwareConfig) -> ReadyCheck:
    """Check the addresses and states before any motion (after Simulator.Initialize, which
    waited for the robot and started the Net F/T stream). Waits up to the tilt's
    first_frame_timeout_s for a fresh tilt (UDP source); a camera's tilt is checked by the
    watchdog when the approach begins (TagTilt only sees frames once the diagram runs)."""
    reasons: list[str] = []
    session = td.session
    status = session.status()
    feedback = session.feedback()
    egm_where = f"{hw.egm.address}:{hw.egm.port}"
    if feedback is None:
        egm = f"{egm_where}: no robot message"
        reasons.append(f"EGM: no message from the robot on {egm_where}")
    else:
        robot = status.robot_address
        egm = (
            f"{egm_where} <- robot {robot[0]}:{robot[1]}, motors {feedback.motor_state.name}, "
            f"MCI {feedback.mci_state.name}, RAPID {feedback.rapid_state.name}, "
            f"fault {status.fault.value}"
        )
        age = status.seconds_since_feedback
        if status.fault != EgmFault.NONE:
            reasons.append(status.fault_text)
        elif not feedback.egm_active:
            reasons.append(
                f"EGM not active: motors {feedback.motor_state.name}, MCI "
                f"{feedback.mci_state.name}, RAPID {feedback.rapid_state.name}"
            )
        elif age is None or age > hw.egm.comm_timeout_s:
            reasons.append(f"EGM: the robot stopped streaming ({age:.3f} s since its last message)")

    netft_where = f"{hw.netft.address}:{hw.netft.port}"
    reading = td.netft.latest()
    if reading is None:
        netft = f"{netft_where}: no record"
        reasons.append(f"Net F/T at {netft_where}: no record")
    else:
        netft = f"{netft_where}: status 0x{td.netft.last_status:08x}"
        if td.netft.is_stale():
            reasons.append(
                f"Net F/T at {netft_where} is stale or unhealthy "
                f"(status 0x{td.netft.last_status:08x})"
            )

    tilt = _check_tilt(td, hw, reasons)

    error_deg = math.nan
    if feedback is not None:
        error = np.abs(np.asarray(feedback.q) - np.asarray(td.scenario.q0))
        error_deg = float(np.degrees(error.max()))
        joint = int(np.argmax(error))
        if error[joint] > hw.q0_tolerance:
            reasons.append(
                f"joint {joint + 1} is {np.degrees(error[joint]):.2f} deg from the scenario's q0 "
                f"(limit {np.degrees(hw.q0_tolerance):.2f} deg): jog the arm to q0 first"
            )
    return ReadyCheck(reasons[0] if reasons else "", egm, netft, tilt, error_deg)


def _check_tilt(td: HardwareTrialDiagram, hw: HardwareConfig, reasons: list[str]) -> str:
    if not isinstance(hw.tilt, UdpTiltConfig):
        return f"camera {hw.tilt.source}: checked when the approach begins"
    cfg = hw.tilt
    where = f"{cfg.address}:{cfg.port}"
    receiver = td.tilt.receiver
    deadline = time.monotonic() + cfg.first_frame_timeout_s
    receiver.wait_for_frame(cfg.first_frame_timeout_s)
    while True:  # a fresh visible frame, within the timeout
        newest = receiver.newest()
        age = receiver.frame_age()
        if newest is not None and newest[0].visible and age <= cfg.fresh_s:
            return f"{where}: theta {np.degrees(newest[0].theta):+.2f} deg, age {age * 1e3:.0f} ms"
        if time.monotonic() >= deadline:
            break
        time.sleep(0.005)
    if newest is None:
        reasons.append(f"tilt: no frame on {where} within {cfg.first_frame_timeout_s:g} s")
        return f"{where}: no frame"
    if not newest[0].visible:
        reasons.append(f"tilt on {where}: the tag is not visible")
        return f"{where}: tag not visible"
    reasons.append(f"tilt on {where} is stale ({age:.3f} s old, limit {cfg.fresh_s:g} s)")
    return f"{where}: stale"


# -- the run ----------------------------------------------------------------------------------


@dataclass
class HardwareRunResult:
    status: str  # "ok" or "refused"
    reason: str
    dry_run: bool
    check: ReadyCheck | None
    online: Estimate | None = None
    offline: Estimate | None = None
    trial: Trial | None = None
    cycle_s: float = 0.0
    max_theta: float = 0.0  # rad, the largest MEASURED tilt
    phase: str = ""
    fault: str = ""  # the safety monitor's reason, "" if none
    sim_s: float = 0.0
    wall_s: float = 0.0
    link: dict = field(default_factory=dict)  # EGM / Net F/T / tilt counters at the end

    def to_json(self) -> dict:
        """DESIGN.md's output contract (offline refit) plus the run's own fields."""
        out = self.offline.to_json() if self.offline is not None else {"status": self.status}
        if self.status != "ok":
            out["status"], out["reason"] = "refused", self.reason
        out["dry_run"] = self.dry_run
        if self.check is not None:
            out["check"] = self.check.to_json()
        if not self.dry_run and self.check is not None and not self.check.reason:
            out.update({"cycle_s": self.cycle_s, "max_theta": self.max_theta, "phase": self.phase})
            out.update({"real_time_s": self.sim_s, "wall_s": self.wall_s, "link": self.link})
        out.update(loop_json(self.online, self.fault))
        return out


@dataclass(frozen=True)
class RunFault:
    """What ended a run on a fault: a short code for logs and the one-line reason. The
    trial's sidecar records it (`fault`), so a log read later says why it stops short."""

    code: str  # "egm_<EgmFault value>", "netft_stale", "tilt_stale", "error", "safety", "stopped"
    message: str

    def to_json(self) -> dict:
        return {"code": self.code, "message": self.message}


def _egm_fault(td: HardwareTrialDiagram) -> RunFault | None:
    status = td.session.status()
    if status.fault == EgmFault.NONE:
        return None
    return RunFault(f"egm_{status.fault.value}", status.fault_text)


class _Watchdog:
    """Simulator monitor: ends the run on the hardware faults the controller cannot see
    (a stale Net F/T stream out of the retract, no fresh tilt as the approach begins)
    and on an EGM fault, keeping the first one."""

    def __init__(self, td: HardwareTrialDiagram, hw: HardwareConfig):
        self._td = td
        self._hw = hw
        self._egm = td.station.GetOutputPort("irb120.egm_fault")
        self._stale = td.station.GetOutputPort("ft_sensor.stale")
        self._stale_since: float | None = None
        self._approach_checked = False
        self._approach_start: float | None = None
        self.fault: RunFault | None = None

    def __call__(self, context) -> EventStatus:
        if self.fault is None:
            self.fault = self._check(context)
        if self.fault is not None:
            return EventStatus.ReachedTermination(self._td.diagram, self.fault.message)
        return EventStatus.Succeeded()

    def _check(self, context) -> RunFault | None:
        td, t = self._td, context.get_time()
        station_context = td.station.GetMyContextFromRoot(context)
        if self._egm.Eval(station_context)[0] != 0:
            return _egm_fault(td)
        phase = td.controller.state(td.controller.GetMyContextFromRoot(context)).phase
        retracting = phase in (Phase.RETRACT, Phase.ABORT_RETRACT, Phase.HOLD)
        if self._stale.Eval(station_context)[0] > 0.5 and not retracting:
            self._stale_since = t if self._stale_since is None else self._stale_since
            if t - self._stale_since >= self._hw.ft_stale_s:
                stale_s = t - self._stale_since
                return RunFault("netft_stale", f"Net F/T stream stale for {stale_s:.2f} s")
        else:
            self._stale_since = None
        if phase == Phase.APPROACH and not self._approach_checked:
            # A fresh, visible tag frame within stale_tilt_s of the approach's start: one
            # dropped frame is what a real tracker does every few frames, not a fault, and
            # the finger covers a millimetre or two of its start gap meanwhile.
            if self._approach_start is None:
                self._approach_start = t
            tilt_context = td.tilt.GetMyContextFromRoot(context)
            visible = td.tilt.GetOutputPort("tag_visible").Eval(tilt_context)[0] > 0.5
            age = td.tilt.GetOutputPort("tilt_age").Eval(tilt_context)[0]
            limit = self._hw.safety.stale_tilt_s
            if visible and age <= limit:
                self._approach_checked = True
            elif t - self._approach_start > limit:
                return RunFault(
                    "tilt_stale",
                    f"no fresh tilt within {limit:.2f} s of the approach's start (visible "
                    f"{visible}, age {age:.2f} s)",
                )
        return None


def run_hardware(
    scenario: Scenario,
    *,
    dry_run: bool = False,
    progress: Callable[[float, str], None] | None = None,
    on_start: Callable[[], None] | None = None,
) -> HardwareRunResult:
    """Check, then (unless dry_run) run one push-retract trial in real time and estimate.

    Returns a refused result with a one-line reason for an infeasible object, a robot or
    sensor that does not answer or is not ready, a fault during the run, or data that do not
    fit. Bad configuration raises UsageError; a port already in use raises OSError.
    `on_start` is called once every check has passed, just before the first motion: the
    place for side effects that only a run should leave behind (an output directory), so
    a refusal or bad input leaves nothing; what it raises ends the run before any motion.
    """
    hw = scenario.hardware
    verdict = check_feasibility(TrialConfig(scenario=scenario))
    if not verdict.feasible:
        return HardwareRunResult("refused", f"not attempted: {verdict.reason}", dry_run, None)
    td = BuildHardwareTrialDiagram(scenario)
    try:
        simulator = Simulator(td.diagram)
        try:
            simulator.Initialize()  # waits for the robot, starts the Net F/T stream
        except (EgmTimeoutError, NetFtTimeoutError) as e:
            return HardwareRunResult("refused", str(e), dry_run, None)
        check = check_ready(td, hw)
        if check.reason:
            return HardwareRunResult("refused", check.reason, dry_run, check)
        if dry_run:
            return HardwareRunResult("ok", "", True, check)
        if on_start is not None:
            on_start()
        return _run_trial(td, hw, simulator, check, progress)
    finally:
        ShutdownHardwareStation(td.station)
        td.close_tilt()


def _start_from(td: HardwareTrialDiagram, context, q: np.ndarray) -> None:
    """DiffIK and the command filters start at the measured joints (no jump)."""
    diffik = td.diagram.GetSubsystemByName("diffik")
    diffik.SetPositions(diffik.GetMyMutableContextFromRoot(context), q)
    for i in range(2):
        filt = td.diagram.GetSubsystemByName(f"command_filter{i}")
        filt.set_initial_output_value(filt.GetMyMutableContextFromRoot(context), q)


def _run_trial(td, hw, simulator: Simulator, check: ReadyCheck, progress) -> HardwareRunResult:
    context = simulator.get_mutable_context()
    _start_from(td, context, np.asarray(td.session.feedback().q, dtype=float))
    watchdog = _Watchdog(td, hw)
    simulator.set_monitor(watchdog)
    pacer = _RealTimePacer(pacing_period(hw), hw.time_scale)
    ctrl_context = td.controller.GetMyContextFromRoot(context)
    t0 = context.get_time()
    start = time.perf_counter()
    stop: RunFault | None = None
    t = t0
    next_progress = t0
    try:
        while t - t0 < hw.max_trial_s:
            status = simulator.AdvanceTo(t + pacer.period)
            t = context.get_time()
            if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                stop = watchdog.fault or _egm_fault(td) or RunFault("stopped", status.message())
                break
            st = td.controller.state(ctrl_context)
            if td.controller.logic.done(st, t):
                break
            if progress is not None and t >= next_progress:
                progress(t - t0, Phase(st.phase).name.lower())
                next_progress += 0.5
            pacer.wait()
    except Exception as e:  # noqa: BLE001 - any failure must end stopped and reported
        stop = RunFault(
            "error", f"stopped by an error: {type(e).__name__}: {str(e).splitlines()[0]}"
        )
    wall = time.perf_counter() - start
    return _collect(td, hw, context, check, stop, t, wall, pacer)


def pacing_period(config: HardwareStationConfig) -> float:
    """Diagram seconds per paced AdvanceTo: the shortest sampling period of the station.

    One AdvanceTo computes its whole interval at once, at the wall time it starts, so every
    sample event inside it reads the drivers' newest data of that moment. Paced per EGM
    period (4 ms), the second Net F/T sample (2 ms) of each interval was the same record
    as the first, labelled 2 ms later: measured on the loopback trial, 27 % of the logged
    F/T rows were such repeats, and duplicating every other sample of a pure-simulation
    log moves its z_c by -1.5 % or +1.0 % (depending on which of each pair is kept) and
    the friction lever from 9.6 mm to 1.5 or 17.9 mm: the estimator takes every row for an
    independent reading of its own instant. Paced per sample period, each sample is taken
    at its own wall time, from the newest record.
    """
    return min(config.egm_period_s, config.ft_period_s)


class _RealTimePacer:
    """Keeps the diagram's clock on the wall clock, one period (pacing_period) at a time,
    WITHOUT catching up. Drake's set_target_realtime_rate would, after a stall of this
    process (the GIL, a busy machine), simulate the missed time as fast as it can: the
    targets of that interval would reach the robot in one burst, a jerk the F/T shows as
    a spike large enough to look like contact, and the samples of that interval would all
    read the same records. Here a stall only delays the diagram's clock."""

    def __init__(self, period: float, time_scale: float = 1.0):
        self.period = period  # diagram seconds per AdvanceTo
        self._wall_period = period / time_scale
        self._next = time.perf_counter() + self._wall_period
        self.stalls = 0  # periods that ended late
        self.behind_s = 0.0  # wall seconds the diagram's clock lost to them

    def wait(self) -> None:
        now = time.perf_counter()
        if now < self._next:
            time.sleep(self._next - now)
            self._next += self._wall_period
        else:
            self.stalls += 1
            self.behind_s += now - self._next
            self._next = now + self._wall_period


def _collect(td, hw, context, check, stop: RunFault | None, t_end: float, wall: float, pacer):
    reason = "" if stop is None else stop.message
    out = collect_outcome(
        td.estimator, td.controller, td.safety, context, t_end, hw.max_trial_s, reason
    )
    if stop is None and out.fault:
        stop = RunFault("safety", out.fault)
    if stop is not None:
        out.trial.meta.extra["fault"] = stop.to_json()
    theta = out.trial.theta[np.isfinite(out.trial.theta)]
    return HardwareRunResult(
        status=out.status,
        reason=out.reason,
        dry_run=False,
        check=check,
        online=out.online,
        offline=out.offline,
        trial=out.trial,
        cycle_s=out.cycle_s,
        max_theta=float(theta.max()) if theta.size else 0.0,
        phase=out.phase,
        fault=out.fault,
        sim_s=float(t_end),
        wall_s=wall,
        link=_link_counters(td, pacer, out.trial.force),
    )


def repeated_rows(force: np.ndarray) -> int:
    """Logged F/T rows identical to the row before: samples that found no new record
    (each record of a live stream carries fresh noise, so an exact repeat is a reused one).
    A lower bound: a reused record is rotated into W with the joints of its own sample, so
    it repeats exactly only when the joints did not change either (within one EGM cycle)."""
    return int(np.all(np.diff(force, axis=0) == 0.0, axis=1).sum()) if len(force) > 1 else 0


def _link_counters(td: HardwareTrialDiagram, pacer: _RealTimePacer, force: np.ndarray) -> dict:
    status = td.session.status()
    out = {
        "egm": {**dataclasses.asdict(status.counters), **dataclasses.asdict(status.sequence)},
        "netft": {
            **dataclasses.asdict(td.netft.sequence_counts()),
            "repeated_samples": repeated_rows(force),
            "samples": len(force),
        },
        "pacing": {
            "period_s": pacer.period,
            "late_periods": pacer.stalls,
            "behind_s": pacer.behind_s,
        },
    }
    if isinstance(td.tilt, UdpTiltSource):
        counts = td.tilt.receiver.counts()
        out["tilt"] = {
            "datagrams": counts.datagrams,
            "malformed": counts.malformed,
            **dataclasses.asdict(counts.sequence),
        }
    return out
