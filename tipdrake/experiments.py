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
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    LogVectorOutput,
)

from tipdrake.closed_loop import (
    AddExperimentSystems,
    TrialConfig,
    collect_outcome,
    loop_json,
    trial_meta,
)
from tipdrake.control.push_logic import Phase
from tipdrake.estimation.estimate import Estimate
from tipdrake.mechanics import PivotGeometry
from tipdrake.noise import TiltNoiseConfig, WrenchNoiseConfig
from tipdrake.station import (
    GetTippingSetup,
    MakeStation,
    ResolveScenario,
    Scenario,
)
from tipdrake.systems.online_estimator import OnlineTipEstimator
from tipdrake.systems.parallel_camera import CloseProcessCameras
from tipdrake.systems.push_controller import PushRetractController
from tipdrake.systems.safety import SafetyMonitor
from tipdrake.systems.truth_tilt import TruthTilt
from tipdrake.trial import Trial, TrialMeta

DONE_CHECK_S = 0.1  # s of simulation between checks whether the controller is done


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


def BuildTrialDiagram(config: TrialConfig, meshcat=None) -> TrialDiagram:
    """The closed-loop diagram of one simulated push-retract trial."""
    scenario = copy.deepcopy(config.scenario)  # the caller's scenario stays as it was
    if config.tilt == "vision":
        scenario.camera.enabled = True
    scenario.ft_sensor.seed = config.seed
    scenario = ResolveScenario(scenario)
    setup = GetTippingSetup(scenario)
    meta = trial_meta(setup, config.eta)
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
    (camera0.image_time), so tilt_age includes the camera's latency.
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
