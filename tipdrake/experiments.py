"""One closed-loop tipping experiment in simulation: build the diagram, run it, collect.

The diagram (BuildTrialDiagram):

    station (MakeStation) --q_meas--> FingertipKinematics --p, R_WS--+
        |  ft_sensor.wrench ----------------------------------------+--> OnlineTipEstimator
        |  object.pose --> TruthTilt (or camera0.rgb_image --> TagTilt) --theta--^    |
        |                                                                     retract|
        +<-- irb120.position <-- DiffIK integrator <-- X_WE_desired -- PushRetractController
                                          SafetyMonitor --abort--------------^

No controller or estimator reads a cheat port; the tilt comes from the camera (TagTilt) or,
with tilt="truth", from the object's pose degraded by the tag noise model (TruthTilt).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    FirstOrderLowPassFilter,
    LogVectorOutput,
    Multiplexer,
)

from tipdrake.control.mpc_speed import SpeedLimits
from tipdrake.control.push_logic import Phase, PushConfig
from tipdrake.control.safety_envelope import MAX_ETA_FLOOR, EnvelopeConfig, eta_floor
from tipdrake.control.safety_rules import SafetyConfig
from tipdrake.estimation.estimate import Estimate, estimate
from tipdrake.estimation.online import OnlineConfig
from tipdrake.faults import LINK_FAULTS, TILT_FAULTS, WRENCH_FAULTS, InjectedFault
from tipdrake.mechanics import STANDARD_GRAVITY, OnsetVerdict, PivotGeometry, onset_verdict
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.station import (
    FINGERTIP_RADIUS,
    SENSOR_FRAME,
    GetTippingSetup,
    GetToolMass,
    MakeArmPlant,
    MakeStation,
    ResolveScenario,
    Scenario,
)
from tipdrake.systems.faults import FreezeAfter, LinkFault, TiltFault, WrenchFault
from tipdrake.systems.kinematics import FingertipKinematics
from tipdrake.systems.online_estimator import OnlineTipEstimator
from tipdrake.systems.parallel_camera import CloseProcessCameras
from tipdrake.systems.push_controller import PushRetractController
from tipdrake.systems.safety import SafetyMonitor
from tipdrake.systems.truth_tilt import TruthTilt
from tipdrake.trial import Trial, TrialMeta

DONE_CHECK_S = 0.1  # s of simulation between checks whether the controller is done


@dataclass
class TrialConfig:
    scenario: Scenario = field(default_factory=Scenario)
    eta: float = 0.1
    controller: str = "mpc"  # or "constant" (the paper's 5 mm/s both ways)
    tilt: str = "truth"  # or "vision" (render the tag and detect it)
    seed: int = 0
    tilt_noise: TiltNoiseConfig = field(default_factory=TiltNoiseConfig)
    # latency: the estimator's debounce and force filter, the command filters and arm lag.
    limits: SpeedLimits = field(default_factory=lambda: SpeedLimits(latency_s=0.1))
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    online: OnlineConfig | None = None  # eta is taken from `eta`
    max_sim_s: float = 150.0
    freeze_wrench_at: float | None = None  # fault injection: the F/T stream freezes then
    fault: InjectedFault | None = None  # fault injection timed from the push (wrench, tilt)
    diffik_period_s: float = 0.004
    command_filter_s: float = 0.01
    hold_s: float = 1.0  # still after the finger is home, before the trial ends


def ideal_sensors(config: TrialConfig) -> TrialConfig:
    """The same trial with error-free sensors: no F/T noise, bias or drift, and no tilt
    noise, zero offset, dropped or flipped frames (the tilt keeps its frame rate). What is
    left in the estimate is the simulation's and the method's own systematic error, which a
    few noisy seeds cannot resolve (benchmarks/bench_closed_loop.py --noiseless)."""
    scenario = copy.deepcopy(config.scenario)
    for f in dataclasses.fields(WrenchNoiseConfig):
        setattr(scenario.ft_sensor.noise, f.name, 0.0)
    tilt = dataclasses.replace(
        config.tilt_noise, sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0, flip_prob=0.0
    )
    return dataclasses.replace(config, scenario=scenario, tilt_noise=tilt)


@dataclass
class TrialDiagram:
    diagram: Diagram
    station: Diagram
    estimator: OnlineTipEstimator
    controller: PushRetractController
    safety: SafetyMonitor
    tilt: object
    truth_log: object  # VectorLogSink of [theta_true]
    meta: TrialMeta
    geometry: PivotGeometry
    scenario: Scenario


@dataclass
class TrialResult:
    status: str  # "ok" or "refused"
    reason: str
    online: Estimate | None  # the estimator's own final full fit
    offline: Estimate  # the recorded log refitted by `tipdrake estimate`'s code
    trial: Trial
    cycle_s: float
    max_theta_true: float
    theta_star_true: float
    toppled: bool
    sim_s: float
    wall_s: float
    fault: str
    phase: str

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")

    def to_json(self) -> dict:
        """DESIGN.md's output contract (from the offline refit) plus simulate's fields."""
        out = self.offline.to_json()
        if self.status != "ok":
            out["status"], out["reason"] = "refused", self.reason
        out.update(
            {
                "cycle_s": self.cycle_s,
                "max_theta": self.max_theta_true,
                "toppled": self.toppled,
                "sim_real_time_factor": self.real_time_factor,
            }
        )
        out.update(loop_json(self.online, self.fault))
        return out


def loop_json(online: Estimate | None, fault: str) -> dict:
    """The closed loop's additions to the output contract: online estimate, safety stop."""
    out: dict = {}
    if online is not None and online.ok:
        c = online.combined
        out["online"] = {"mass": c.mass, "z_c": c.z_c, "theta_star": c.theta_star}
    if fault:
        out["safety_fault"] = fault
    return out


def _meta(setup, eta: float) -> TrialMeta:
    return TrialMeta(
        pivot_point=np.asarray(setup.pivot_point_W, dtype=float),
        pivot_axis=np.asarray(setup.pivot_axis_W, dtype=float),
        com_xy=np.asarray(setup.com_xy_W, dtype=float),
        eta=eta,
        object=setup.name,
        truth={"mass": float(setup.mass), "z_c": float(setup.z_c)},
        tool_mass=GetToolMass(),
    )


def check_feasibility(config: TrialConfig) -> OnsetVerdict:
    """Does the object tip before it slides at the scenario's push height? (mass-free: both
    onset forces scale with the weight). Decided from geometry and friction alone, before
    anything moves, so an inadmissible object is refused, not attempted."""
    scenario = ResolveScenario(config.scenario)
    setup = GetTippingSetup(scenario)
    u = np.asarray(setup.push_direction_W)
    face_offset = float((np.asarray(setup.pivot_point_W) - np.asarray(setup.p_W_near_face)) @ u)
    return onset_verdict(
        mass=1.0,
        d=setup.d,
        push_height=float(setup.push_height - setup.pivot_point_W[2]),
        face_offset=face_offset,
        mu_table=scenario.table_friction,
        mu_finger=scenario.fingertip_friction,
    )


@dataclass(frozen=True)
class EtaVerdict:
    """eta as the trial will run it: the requested one, or the envelope's floor above it."""

    eta: float
    floor: float
    note: str = ""  # set when eta was raised
    refused: str = ""  # set when no eta is safe for this object at this speed


def check_eta(config: TrialConfig) -> EtaVerdict:
    """The smallest eta the theta* watchdog can guarantee for this object and speed, before
    anything moves (tipdrake.control.safety_envelope.eta_floor on the object's own theta*,
    the speed the trigger is met at, the tilt's age and the F/T noise). A simulated object's
    theta* is known from its model; on a real rig only the online floor can act."""
    scenario = ResolveScenario(config.scenario)
    setup = GetTippingSetup(scenario)
    envelope = _envelope(config)
    lever = float(setup.push_height - setup.pivot_point_W[2])
    speed = config.limits.v_min if config.controller == "mpc" else PushConfig().speed
    tilt_age = config.tilt_noise.latency_s + 1.0 / config.tilt_noise.rate_hz
    rate = scenario.ft_sensor.rate_hz
    alpha = 1.0 - math.exp(-1.0 / (rate * OnlineConfig().force_tau_s))
    noise = scenario.ft_sensor.noise.force_sd * math.sqrt(alpha / (2.0 - alpha))
    f_max = setup.mass * STANDARD_GRAVITY * setup.d / lever
    tilt_sd = math.radians(config.tilt_noise.sd_deg)
    floor = eta_floor(
        setup.theta_star, speed, 1.0 / lever, envelope, noise / f_max, tilt_age, tilt_sd
    )
    if floor > MAX_ETA_FLOOR:
        return EtaVerdict(
            config.eta,
            floor,
            refused=f"no eta up to {MAX_ETA_FLOOR:g} leaves the theta* watchdog room to stop "
            f"{setup.name} (theta* {math.degrees(setup.theta_star):.1f} deg) at "
            f"{1e3 * speed:.1f} mm/s",
        )
    if config.eta >= floor:
        return EtaVerdict(config.eta, floor)
    note = (
        f"eta {config.eta:g} raised to {floor:.3f}, the smallest the theta* watchdog can "
        f"guarantee for {setup.name} (theta* {math.degrees(setup.theta_star):.1f} deg) at "
        f"{1e3 * speed:.1f} mm/s"
    )
    return EtaVerdict(floor, floor, note=note)


def _envelope(config: TrialConfig) -> EnvelopeConfig:
    """The safety envelope with the controller's own reaction time and braking."""
    return dataclasses.replace(
        config.safety.envelope, latency_s=config.limits.latency_s, decel=config.limits.a_max
    )


def AddExperimentSystems(
    builder: DiagramBuilder,
    station,
    tilt,
    scenario: Scenario,
    setup,
    meta: TrialMeta,
    config: TrialConfig,
    wrench_lag_ticks: int = 0,
):
    """Everything above the station, shared by simulation and the real arm: kinematics,
    the online estimator, the push-retract controller, the safety monitor and differential
    IK. `station` exports the DESIGN.md ports; `tilt` outputs theta, tag_visible, theta_age.
    wrench_lag_ticks: F/T sample periods by which the station's wrench trails its measured
    joints (OnlineTipEstimator). Returns (estimator, controller, safety)."""
    geometry = meta.geometry()
    arm, fingertip = MakeArmPlant(scenario)
    kin = builder.AddNamedSystem(
        "kinematics", FingertipKinematics(arm, fingertip, arm.GetFrameByName(SENSOR_FRAME))
    )
    measured = station.GetOutputPort("irb120.position_measured")
    fault_systems = []
    link = None
    if config.fault is not None and config.fault.kind in LINK_FAULTS:
        link = builder.AddNamedSystem(
            "fault_link", LinkFault(config.fault, 1.0 / scenario.ft_sensor.rate_hz)
        )
        builder.Connect(measured, link.GetInputPort("irb120.position_measured"))
        measured = link.GetOutputPort("irb120.position_measured")
        fault_systems.append(link)
    builder.Connect(measured, kin.get_input_port())

    envelope = _envelope(config)
    online = config.online or OnlineConfig()
    online = dataclasses.replace(
        online,
        eta=config.eta,
        friction_arm=FINGERTIP_RADIUS,
        # The safety monitor's own envelope, unless the caller turned the floor off.
        envelope=None if online.envelope is None else envelope,
    )
    est = builder.AddNamedSystem(
        "estimator",
        OnlineTipEstimator(
            geometry,
            meta,
            online,
            rate_hz=scenario.ft_sensor.rate_hz,
            wrench_lag_ticks=wrench_lag_ticks,
        ),
    )
    wrench = station.GetOutputPort("ft_sensor.wrench")
    if config.freeze_wrench_at is not None:
        freeze = builder.AddNamedSystem(
            "fault_freeze_wrench",
            FreezeAfter(6, config.freeze_wrench_at, 1.0 / scenario.ft_sensor.rate_hz),
        )
        builder.Connect(wrench, freeze.get_input_port())
        wrench = freeze.get_output_port()
    if config.fault is not None and config.fault.kind in WRENCH_FAULTS:
        period = 1.0 / scenario.ft_sensor.rate_hz
        fault = builder.AddNamedSystem("fault_wrench", WrenchFault(config.fault, period))
        builder.Connect(wrench, fault.GetInputPort("ft_sensor.wrench"))
        wrench = fault.GetOutputPort("ft_sensor.wrench")
        fault_systems.append(fault)
    if config.fault is not None and config.fault.kind in TILT_FAULTS:
        fault = builder.AddNamedSystem(
            "fault_tilt", TiltFault(config.fault, 1.0 / scenario.ft_sensor.rate_hz)
        )
        for port in ("theta", "tag_visible", "theta_age"):
            builder.Connect(tilt.GetOutputPort(port), fault.GetInputPort(port))
        tilt = fault
        fault_systems.append(fault)
    builder.Connect(wrench, est.GetInputPort("ft_sensor.wrench"))
    builder.Connect(kin.GetOutputPort("fingertip.position"), est.GetInputPort("fingertip.position"))
    builder.Connect(kin.GetOutputPort("sensor.rotation"), est.GetInputPort("sensor.rotation"))
    builder.Connect(tilt.GetOutputPort("theta"), est.GetInputPort("theta"))
    builder.Connect(tilt.GetOutputPort("tag_visible"), est.GetInputPort("tag_visible"))
    builder.Connect(tilt.GetOutputPort("theta_age"), est.GetInputPort("theta_age"))

    # Start pose and how fast the tilt grows per metre of push (rigid contact kinematics).
    plant_context = arm.CreateDefaultContext()
    arm.SetPositions(plant_context, np.asarray(scenario.q0))
    X_WF0 = fingertip.CalcPoseInWorld(plant_context)
    lever = float(X_WF0.translation()[2] - setup.pivot_point_W[2])
    push = PushConfig(controller=config.controller, limits=config.limits, hold_s=config.hold_s)
    ctrl = builder.AddNamedSystem(
        "controller",
        PushRetractController(
            X_WF0,
            setup.push_direction_W,
            push,
            dtheta_dx=1.0 / lever,
            period_s=config.diffik_period_s,
        ),
    )
    for name in ("retract", "contact", "force", "f_safe", "force_model"):
        builder.Connect(est.GetOutputPort(name), ctrl.GetInputPort(name))
    builder.Connect(est.GetOutputPort("theta"), ctrl.GetInputPort("theta"))
    builder.Connect(ctrl.GetOutputPort("ft_sensor.tare"), station.GetInputPort("ft_sensor.tare"))
    builder.Connect(ctrl.GetOutputPort("phase"), est.GetInputPort("phase"))
    for fault in fault_systems:
        builder.Connect(ctrl.GetOutputPort("phase"), fault.GetInputPort("phase"))

    safety = builder.AddNamedSystem(
        "safety",
        SafetyMonitor(
            dataclasses.replace(config.safety, envelope=envelope),
            geometry,
            period_s=1.0 / scenario.ft_sensor.rate_hz,
        ),
    )
    builder.Connect(wrench, safety.GetInputPort("ft_sensor.wrench"))
    builder.Connect(tilt.GetOutputPort("theta"), safety.GetInputPort("theta"))
    builder.Connect(tilt.GetOutputPort("theta_age"), safety.GetInputPort("theta_age"))
    builder.Connect(
        kin.GetOutputPort("fingertip.position"), safety.GetInputPort("fingertip.position")
    )
    builder.Connect(est.GetOutputPort("theta_star"), safety.GetInputPort("theta_star"))
    builder.Connect(est.GetOutputPort("contact"), safety.GetInputPort("contact"))
    builder.Connect(ctrl.GetOutputPort("phase"), safety.GetInputPort("phase"))
    builder.Connect(safety.GetOutputPort("abort"), ctrl.GetInputPort("abort"))

    params = DifferentialInverseKinematicsParameters(arm.num_positions(), arm.num_velocities())
    params.set_joint_position_limits((arm.GetPositionLowerLimits(), arm.GetPositionUpperLimits()))
    v_max = arm.GetVelocityUpperLimits()
    params.set_joint_velocity_limits((-v_max, v_max))
    params.set_nominal_joint_position(np.asarray(scenario.q0))
    params.set_joint_centering_gain(np.zeros((6, 6)))
    diffik = builder.AddNamedSystem(
        "diffik",
        DifferentialInverseKinematicsIntegrator(arm, fingertip, config.diffik_period_s, params),
    )
    builder.Connect(ctrl.GetOutputPort("X_WE_desired"), diffik.GetInputPort("X_AE_desired"))
    state = builder.AddNamedSystem("irb120_state_mux", Multiplexer([6, 6]))
    builder.Connect(measured, state.get_input_port(0))
    builder.Connect(station.GetOutputPort("irb120.velocity_estimated"), state.get_input_port(1))
    builder.Connect(state.get_output_port(), diffik.GetInputPort("robot_state"))
    # Open loop: the integrator tracks its own joint state (no sag-induced drift feedback).
    use_state = builder.AddNamedSystem(
        "diffik_open_loop", ConstantValueSource(AbstractValue.Make(False))
    )
    builder.Connect(use_state.get_output_port(), diffik.GetInputPort("use_robot_state"))
    # DiffIK updates in steps every diffik_period_s; the station differentiates its input to
    # get the PD's desired velocity, so steps would shake the arm (and alias into the F/T
    # samples as a fake steady force). A first-order filter makes the command smooth.
    # Two cascaded first-order filters: the 250 Hz staircase is attenuated to a few per cent
    # of the speed's own size, at the cost of 2 x command_filter_s of lag.
    smooth = [
        builder.AddNamedSystem(
            f"command_filter{i}", FirstOrderLowPassFilter(config.command_filter_s, 6)
        )
        for i in range(2)
    ]
    builder.Connect(diffik.GetOutputPort("joint_positions"), smooth[0].get_input_port())
    builder.Connect(smooth[0].get_output_port(), smooth[1].get_input_port())
    command = smooth[1].get_output_port()
    if link is not None:
        builder.Connect(command, link.GetInputPort("irb120.position"))
        command = link.GetOutputPort("irb120.position")
    builder.Connect(command, station.GetInputPort("irb120.position"))
    return est, ctrl, safety


def BuildTrialDiagram(config: TrialConfig, meshcat=None) -> TrialDiagram:
    """The closed-loop diagram of one simulated push-retract trial."""
    scenario = copy.deepcopy(config.scenario)  # the caller's scenario stays as it was
    if config.tilt == "vision":
        scenario.camera.enabled = True
    scenario.ft_sensor.seed = config.seed
    scenario = ResolveScenario(scenario)
    setup = GetTippingSetup(scenario)
    meta = _meta(setup, config.eta)
    geometry = meta.geometry()

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat=meshcat))
    if config.tilt == "vision":
        tilt = _add_tag_tilt(builder, station, scenario, setup)
    else:
        tilt = builder.AddNamedSystem(
            "tilt", TruthTilt(setup.pivot_axis_W, config.tilt_noise, seed=config.seed + 1)
        )
        builder.Connect(station.GetOutputPort("object.pose"), tilt.GetInputPort("object.pose"))
    truth = builder.AddNamedSystem(
        "truth_tilt",
        TruthTilt(
            setup.pivot_axis_W,
            TiltNoiseConfig(rate_hz=100.0, sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0),
        ),
    )
    builder.Connect(station.GetOutputPort("object.pose"), truth.GetInputPort("object.pose"))
    truth_log = LogVectorOutput(truth.GetOutputPort("theta_true"), builder, 0.01)

    # The simulated F/T is a sampled state that ticks with the estimator; the plant's joints
    # are read as they are: the wrench trails them by one sample.
    est, ctrl, safety = AddExperimentSystems(
        builder, station, tilt, scenario, setup, meta, config, wrench_lag_ticks=1
    )
    diagram = builder.Build()
    diagram.set_name("tipdrake_trial")
    return TrialDiagram(
        diagram, station, est, ctrl, safety, tilt, truth_log, meta, geometry, scenario
    )


def _add_tag_tilt(builder, station, scenario: Scenario, setup):
    """TagTilt on the station's camera0, with the pivot axis seen from the pose the station
    renders from (CameraPoseOf), so the same theta sign and rest as the truth tilt.

    It ticks one millisecond (a plant step) after each frame appears (output_delay after its
    capture): ticking together, Drake's simultaneous updates would hand it the previous
    frame, 1/rate_hz more lag (measured on the box at eta 0.5: the estimates 0.5 % from the
    truth-tilt trial's with that lag, 0.1 % without). Frames carry their capture time
    (camera0.image_time), so theta_age includes the camera's latency.
    """
    from tipdrake.objects import TAG_ID, TAG_SIZE
    from tipdrake.station import CameraPoseOf
    from tipdrake.systems.tag_tilt import TagTilt
    from tipdrake.vision.intrinsics import CameraIntrinsics as Intrinsics

    cam = scenario.camera
    intrinsics = Intrinsics.from_fov_y(cam.width, cam.height, cam.fov_y)
    tilt = builder.AddNamedSystem(
        "tilt",
        TagTilt(
            intrinsics,
            TAG_SIZE,
            tag_id=TAG_ID,
            axis_W=setup.pivot_axis_W,
            X_WC=CameraPoseOf(scenario),
            rate_hz=cam.rate_hz,
            frame_offset_s=(cam.output_delay_s() + 1e-3) % (1.0 / cam.rate_hz),
            image_time_input=True,
        ),
    )
    for port in ("camera0.rgb_image", "camera0.image_time"):
        builder.Connect(station.GetOutputPort(port), tilt.GetInputPort(port))
    return tilt


def run_trial(
    config: TrialConfig,
    meshcat=None,
    progress: Callable[[float, str], None] | None = None,
) -> tuple[TrialResult, TrialDiagram, Simulator]:
    """Build and simulate one trial until the controller is done (or max_sim_s).

    The diagram and simulator come back for inspection; a process camera's worker is closed,
    so the simulator is not to be advanced again."""
    td = BuildTrialDiagram(config, meshcat=meshcat)
    diagram = td.diagram
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diffik_context = td.diagram.GetSubsystemByName("diffik").GetMyMutableContextFromRoot(context)
    td.diagram.GetSubsystemByName("diffik").SetPositions(diffik_context, np.asarray(td.scenario.q0))
    for i in range(2):
        filt = td.diagram.GetSubsystemByName(f"command_filter{i}")
        filt.set_initial_output_value(
            filt.GetMyMutableContextFromRoot(context), np.asarray(td.scenario.q0)
        )
    if meshcat is not None:
        from tipdrake.replay import StartRecording

        StartRecording(td.station)
    simulator.Initialize()
    ctrl_context = td.controller.GetMyContextFromRoot(context)
    start = time.perf_counter()
    t = 0.0
    while t < config.max_sim_s:
        # Short advances, so a finished trial stops within DONE_CHECK_S of its end.
        t = min(t + DONE_CHECK_S, config.max_sim_s)
        simulator.AdvanceTo(t)
        st = td.controller.state(ctrl_context)
        if progress is not None:
            progress(t, Phase(st.phase).name.lower())
        if td.controller.logic.done(st, t):
            break
    wall = time.perf_counter() - start
    result = _collect(td, simulator, config, t, wall)
    CloseProcessCameras(td.diagram)  # or its worker lives on: pydrake keeps the diagram
    return result, td, simulator


@dataclass
class Outcome:
    """What any trial (simulated or real) ends with, read from the experiment systems."""

    status: str
    reason: str
    trial: Trial
    online: Estimate | None
    offline: Estimate
    fault: str
    phase: str
    cycle_s: float  # first contact until the finger is back at its start


def collect_outcome(
    est_sys, ctrl_sys, safety_sys, context, t_end: float, max_s: float, stop_reason: str = ""
) -> Outcome:
    """The log, both estimates and the verdict: the first of a stop reason from outside
    (a link fault), a safety fault, an aborted retract, an unfinished cycle, or a log the
    estimator refuses."""
    est = est_sys.estimator(est_sys.GetMyContextFromRoot(context))
    st = ctrl_sys.state(ctrl_sys.GetMyContextFromRoot(context))
    fault = str(
        safety_sys.GetOutputPort("fault_reason").Eval(safety_sys.GetMyContextFromRoot(context))
    )
    trial = est.trial()
    online = est.full_fit() if est.n_samples > 100 else None
    offline = estimate(trial)
    if stop_reason:
        status, reason = "refused", stop_reason
    elif fault:
        status, reason = "refused", f"safety: {fault}"
    elif st.phase == Phase.ABORT_RETRACT or (st.phase == Phase.HOLD and st.reason):
        status, reason = "refused", st.reason
    elif not ctrl_sys.logic.done(st, t_end):
        status, reason = "refused", f"the trial did not finish within {max_s:.0f} s"
    elif not offline.ok:
        status, reason = "refused", offline.reason
    else:
        status, reason = "ok", ""
    cycle = float(st.t_home - st.t_contact) if np.isfinite(st.t_home - st.t_contact) else 0.0
    return Outcome(
        status, reason, trial, online, offline, fault, Phase(st.phase).name.lower(), cycle
    )


def _collect(td: TrialDiagram, simulator: Simulator, config: TrialConfig, t_end, wall):
    context = simulator.get_context()
    out = collect_outcome(td.estimator, td.controller, td.safety, context, t_end, config.max_sim_s)
    log = td.truth_log.FindLog(context)
    theta_true = log.data()[0]
    theta_star_true = float(np.arctan2(td.meta.geometry().d, td.meta.truth["z_c"]))
    max_theta = float(np.max(theta_true)) if theta_true.size else 0.0
    toppled = bool(max_theta >= theta_star_true)
    status, reason = out.status, out.reason
    if toppled:
        status, reason = "refused", "the object toppled"
    return TrialResult(
        status=status,
        reason=reason,
        online=out.online,
        offline=out.offline,
        trial=out.trial,
        cycle_s=out.cycle_s,
        max_theta_true=max_theta,
        theta_star_true=theta_star_true,
        toppled=toppled,
        sim_s=float(context.get_time()),
        wall_s=wall,
        fault=out.fault,
        phase=out.phase,
    )
