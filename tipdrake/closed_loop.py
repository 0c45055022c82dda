"""The closed loop above the station, shared by simulation (tipdrake.experiments) and the
real arm (tipdrake.hardware.run): the trial's configuration, the checks made before anything
moves (tip before slide, the smallest safe eta), the experiment systems (kinematics, online
estimator, push-retract controller, safety monitor, differential IK) and the outcome read
from them. It knows only the station's ports, never what is behind them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantValueSource,
    FirstOrderLowPassFilter,
    Multiplexer,
)

from tipdrake.control.mpc_speed import SpeedLimits
from tipdrake.control.push_logic import Phase, PushConfig
from tipdrake.control.safety_envelope import MAX_ETA_FLOOR, EnvelopeConfig, eta_floor
from tipdrake.control.safety_rules import SafetyConfig
from tipdrake.estimation.estimate import Estimate, estimate
from tipdrake.estimation.online import OnlineConfig
from tipdrake.eta import DEFAULT_ETA
from tipdrake.faults import LINK_FAULTS, TILT_FAULTS, WRENCH_FAULTS, InjectedFault
from tipdrake.mechanics import STANDARD_GRAVITY, OnsetVerdict, onset_verdict
from tipdrake.noise import TiltNoiseConfig
from tipdrake.station import (
    FINGERTIP_RADIUS,
    SENSOR_FRAME,
    GetTippingSetup,
    GetToolMass,
    MakeArmPlant,
    ResolveScenario,
    Scenario,
)
from tipdrake.systems.faults import FreezeAfter, LinkFault, TiltFault, WrenchFault
from tipdrake.systems.kinematics import FingertipKinematics
from tipdrake.systems.online_estimator import OnlineTipEstimator
from tipdrake.systems.push_controller import PushRetractController
from tipdrake.systems.safety import SafetyMonitor
from tipdrake.trial import Trial, TrialMeta


@dataclass
class TrialConfig:
    scenario: Scenario = field(default_factory=Scenario)
    eta: float = DEFAULT_ETA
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


def loop_json(online: Estimate | None, fault: str) -> dict:
    """The closed loop's additions to the output contract: online estimate, safety stop."""
    out: dict = {}
    if online is not None and online.ok:
        c = online.combined
        out["online"] = {"mass": c.mass, "z_c": c.z_c, "theta_star": c.theta_star}
    if fault:
        out["safety_fault"] = fault
    return out


_FROM_MODEL = object()  # trial_meta's default: the truth of the object's model


def trial_meta(setup, eta: float, truth=_FROM_MODEL, tool_mass: float | None = None) -> TrialMeta:
    """The log's sidecar: the setup's declared pivot and planar CoM, and the truth, which is
    the object model's in simulation and on a real rig what the caller measured otherwise
    ({"mass", "z_c"}, or None). tool_mass: the tool the F/T reads (None: the tool model's)."""
    if truth is _FROM_MODEL:
        truth = {"mass": float(setup.mass), "z_c": float(setup.z_c)}
    return TrialMeta(
        pivot_point=np.asarray(setup.pivot_point_W, dtype=float),
        pivot_axis=np.asarray(setup.pivot_axis_W, dtype=float),
        com_xy=np.asarray(setup.com_xy_W, dtype=float),
        eta=eta,
        object=setup.name,
        truth=truth,
        tool_mass=GetToolMass() if tool_mass is None else tool_mass,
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
    IK. `station` exports the DESIGN.md ports; `tilt` outputs theta, tag_visible, tilt_age.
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
        for port in ("theta", "tag_visible", "tilt_age"):
            builder.Connect(tilt.GetOutputPort(port), fault.GetInputPort(port))
        tilt = fault
        fault_systems.append(fault)
    builder.Connect(wrench, est.GetInputPort("ft_sensor.wrench"))
    builder.Connect(kin.GetOutputPort("fingertip.position"), est.GetInputPort("fingertip.position"))
    builder.Connect(kin.GetOutputPort("sensor.rotation"), est.GetInputPort("sensor.rotation"))
    builder.Connect(tilt.GetOutputPort("theta"), est.GetInputPort("theta"))
    builder.Connect(tilt.GetOutputPort("tag_visible"), est.GetInputPort("tag_visible"))
    builder.Connect(tilt.GetOutputPort("tilt_age"), est.GetInputPort("tilt_age"))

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
    builder.Connect(tilt.GetOutputPort("tilt_age"), safety.GetInputPort("tilt_age"))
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
