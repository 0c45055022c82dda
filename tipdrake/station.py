"""The simulated tipping rig: IRB120 + wrist F/T sensor + ball finger, a table, one object.

`MakeStation(scenario)` returns a Diagram exporting the same port names as the hardware
station, `MakeStation(scenario, hardware=True)` (DESIGN.md), so controllers and estimators
run unchanged on either:

  inputs   irb120.position (6, rad, desired joints), ft_sensor.tare (1)
  outputs  irb120.position_measured (6), irb120.velocity_estimated (6),
           ft_sensor.wrench (6: torque then force, sensor frame, tared, noisy),
           irb120.egm_fault (1, 0: none), ft_sensor.stale (1, 0: fresh) -- a simulated
           link never faults, so a monitor written for the real arm runs here unchanged,
           camera0.rgb_image, camera0.image_time (only when scenario.camera.enabled)
  cheats   object.pose (RigidTransform), object.state (13), contact_results,
           ft_sensor.wrench_true (noiseless, untared), irb120.state (12): CHEAT_PORTS,
           which the hardware station does not have

Frames (model instance `tool`): sensor frame `ft_sensor` (origin on the flange face, +z
along the tool), fingertip frame `fingertip` (ball centre, same axes). Controllers do their
kinematics on `MakeArmPlant(scenario)` from MEASURED joints, never on the cheat ports.

Why the choices: the arm is position controlled by in-plant PD (needs SAP or lagged),
fed through a StateInterpolatorWithDiscreteDerivative so the input is positions only, like
EGM. Gravity is off on the arm (a real IRB120 compensates its own weight) but on for the
tool, so the untared sensor sees the tool weight as the real one does. Objects are rigid
hydroelastic on a compliant slab (pivot edge barely sinks) and start 1e-6 m above it (a
rigid face flush with a compliant one aborts Drake).
"""

import copy
import dataclasses
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    ClippingRange,
    CollisionFilterDeclaration,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    MeshcatVisualizer,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import Frame, WeldJoint
from pydrake.solvers import Solve
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    StateInterpolatorWithDiscreteDerivative,
    ZeroOrderHold,
)
from pydrake.systems.sensors import CameraInfo, ImageRgba8U, RgbdSensor
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.errors import UsageError
from tipdrake.hardware.station import HardwareStationConfig, MakeHardwareStation
from tipdrake.noise import WrenchNoiseConfig
from tipdrake.objects import (
    PACKAGE_NAME,
    TippingSetup,
    derive_tipping_setup,
    load_object_geometry,
    models_dir,
    resolve_object,
    resting_offset_z,
)
from tipdrake.systems.ft_sensor import FtSensor
from tipdrake.systems.parallel_camera import CaptureTime, ProcessCamera

CHEAT_PORTS = (
    "object.pose",
    "object.state",
    "contact_results",
    "ft_sensor.wrench_true",
    "irb120.state",
)
ARM_URL = f"package://{PACKAGE_NAME}/irb120/irb120.sdf"
TOOL_URL = f"package://{PACKAGE_NAME}/irb120/tool.sdf"
TABLE_URL = f"package://{PACKAGE_NAME}/objects/table.sdf"
ARM_MODEL, TOOL_MODEL, OBJECT_MODEL = "irb120", "tool", "object"
SENSOR_FRAME, FINGERTIP_FRAME, FT_WELD = "ft_sensor", "fingertip", "ft_sensor_weld"
FINGERTIP_RADIUS = 0.013  # m (tool.sdf)
START_CLEARANCE = 1e-6  # m between the object's bottom and the slab at t = 0
RENDERER = "vtk"
# The sensor frame is the flange frame turned +90 deg about y: its z is the flange x axis.
X_FLANGE_SENSOR = RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), np.zeros(3))
# IK seed for push poses: elbow up, wrist bent down so the finger is horizontal.
NOMINAL_PUSH_SEED = np.array([0.0, 0.5, 0.7, 0.0, -1.2, 0.0])


@dataclass
class PlanarPose:
    """A pose on the table: position (m) in W and yaw (rad) about z."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


def _yaml_schema_of(config_class: type) -> type:
    """A copy of a dataclass with its string annotations resolved.

    pydrake's yaml reads dataclass field types literally, and tipdrake.noise uses postponed
    annotations (strings); this keeps WrenchNoiseConfig the single definition of the fields.
    """
    hints = typing.get_type_hints(config_class)
    return dataclasses.make_dataclass(
        config_class.__name__,
        [
            (f.name, hints[f.name], field(default=f.default))
            for f in dataclasses.fields(config_class)
        ],
        namespace={"__doc__": config_class.__doc__},
    )


WrenchNoiseSchema = _yaml_schema_of(WrenchNoiseConfig)


@dataclass
class FtSensorConfig:
    """Simulated F/T sensor. noise takes WrenchNoiseConfig's fields (a WrenchNoiseConfig
    instance may be assigned in code too)."""

    rate_hz: float = 500.0
    noise: WrenchNoiseSchema = field(default_factory=WrenchNoiseSchema)
    seed: int = 0

    def noise_config(self) -> WrenchNoiseConfig:
        return WrenchNoiseConfig(**dataclasses.asdict(self.noise))


CAMERA_RENDERERS = ("process", "inline")


@dataclass
class CameraConfig:
    """Pinhole camera; default pose (X_WC = None): looking along the pivot axis at the
    object's tag from `distance`, as in the paper's rig (the tilt is the tag's in-plane
    rotation). Default fov_y gives fy = 1000 px at 480 rows.

    Timing (both renderers, RgbdSensorAsync's semantics): frame i is captured at i / rate_hz
    and appears on camera0.rgb_image `output_delay` s later, the camera's latency (exposure,
    readout, USB); camera0.image_time gives its capture time. None: 0.9 / rate_hz, which
    leaves the process renderer most of a period to render in parallel.

    renderer: "process" renders in a worker process on another core
    (tipdrake.systems.parallel_camera), "inline" renders on the simulation's thread
    (RgbdSensor + zero-order holds; no multiprocessing needed, and output_delay may be 0).
    """

    enabled: bool = False
    width: int = 640
    height: int = 480
    fov_y: float = float(2 * np.arctan(240.0 / 1000.0))  # rad
    rate_hz: float = 30.0
    distance: float = 0.6  # m, tag to camera, for the default pose
    X_WC: Transform | None = None
    renderer: str = "process"
    output_delay: float | None = None  # s

    def output_delay_s(self) -> float:
        """The capture-to-output latency in s (output_delay, or its default)."""
        return 0.9 / self.rate_hz if self.output_delay is None else float(self.output_delay)


def _default_plant_config() -> MultibodyPlantConfig:
    # SAP softens any contact stiffer than its time step resolves (the near-rigid regime,
    # threshold 1 by default). The table (E 1e10) is such a contact: softened, its support
    # under the pivot edge sank inside the edge, a load-dependent lever that cost the box
    # -0.9 % in mass and -1.5 % in z_c (noiseless, eta 0.65, 1 ms step; monitor -1.7 %).
    # At 0.3 the box and monitor fit within 0.3 % and 0.45 %. 0.1 is as accurate, but a
    # rigid mesh dropped on a table of friction 0.1 then skids about for seconds.
    return MultibodyPlantConfig(
        time_step=1e-3,
        contact_model="hydroelastic_with_fallback",
        discrete_contact_approximation="sap",
        sap_near_rigid_threshold=0.3,
    )


def _default_base() -> Transform:
    return Transform(translation=[0.0, 0.0, 0.035])


@dataclass
class Scenario:
    """One simulated experiment. Load from YAML with LoadScenario (models/scenarios/*.yaml).

    object: a catalogue name (tipdrake.objects.OBJECTS) or a path to an object SDF.
    object_pose: where its model frame stands on the table (z comes from the table); None:
    yawed with the push, its pivot `pivot_distance` in front of the robot base along the
    push (irb120.md: 0.66 m). push_yaw: direction of the push in W (rad about z; 0 = +x).
    push_height: above the table top (None: the object's recommended one). q0: initial arm
    configuration (rad); None: PushStartConfiguration with the ball `start_gap` m behind the
    near face (a real rig wants room for a misplaced object; a simulation, where the face is
    where the model says, can start closer and skip idle seconds). Friction values are the effective
    pair coefficients (object-table, finger-object). fingertip_mesh_resolution: the
    fingertip's hydroelastic mesh resolution hint (m); None: the tool model's (4 mm,
    converged). Coarser is faster and less faithful (models/irb120/tool.sdf).
    hardware: the real rig's EGM and Net F/T (MakeStation(..., hardware=True)); unused in
    simulation.
    """

    object: str = "box"
    object_pose: PlanarPose | None = None
    pivot_distance: float = 0.66
    push_yaw: float = 0.0
    push_height: float | None = None
    robot_base: Transform = field(default_factory=_default_base)
    table_top_z: float = 0.0
    table_center: PlanarPose = field(default_factory=lambda: PlanarPose(x=0.4))
    q0: list[float] | None = None
    start_gap: float = 0.01
    table_friction: float = 0.6
    fingertip_friction: float = 0.4
    fingertip_mesh_resolution: float | None = None
    plant: MultibodyPlantConfig = field(default_factory=_default_plant_config)
    ft_sensor: FtSensorConfig = field(default_factory=FtSensorConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    hardware: HardwareStationConfig = field(default_factory=HardwareStationConfig)

    @property
    def push_direction_W(self) -> np.ndarray:
        return np.array([np.cos(self.push_yaw), np.sin(self.push_yaw), 0.0])


def LoadScenario(
    filename: str | None = None, data: str | None = None, defaults: Scenario | None = None
) -> Scenario:
    """A Scenario from a YAML file or string, fields missing there taken from defaults."""
    defaults = Scenario() if defaults is None else defaults
    if filename is None and data is None:
        return copy.deepcopy(defaults)
    try:
        return yaml_load_typed(schema=Scenario, filename=filename, data=data, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        source = filename if filename is not None else "scenario data"
        raise UsageError(f"{source}: bad scenario ({str(e).splitlines()[0]})") from None


def _make_parser(plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    return parser


def _add_arm_and_tool(plant: MultibodyPlant, parser: Parser, X_WBase: RigidTransform):
    """IRB120 welded to W at X_WBase, tool welded to the flange by `ft_sensor_weld`."""
    (arm,) = parser.AddModels(url=ARM_URL)
    (tool,) = parser.AddModels(url=TOOL_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", arm), X_WBase)
    weld = plant.AddJoint(
        WeldJoint(
            FT_WELD,
            plant.GetFrameByName("link_6", arm),
            plant.GetFrameByName(SENSOR_FRAME, tool),
            X_FLANGE_SENSOR,
        )
    )
    plant.set_gravity_enabled(arm, False)
    return arm, tool, weld


def MakeArmPlant(scenario: Scenario) -> tuple[MultibodyPlant, Frame]:
    """Arm + tool only (no table, no object), finalized: for FK/IK from measured joints.

    Returns (plant, fingertip_frame); the sensor frame is plant.GetFrameByName("ft_sensor").
    """
    plant = MultibodyPlant(0.0)
    _add_arm_and_tool(plant, _make_parser(plant), scenario.robot_base.GetDeterministicValue())
    plant.Finalize()
    return plant, plant.GetFrameByName(FINGERTIP_FRAME)


def GetSensorToFingertip(scenario: Scenario | None = None) -> RigidTransform:
    """X_SF, the fixed pose of the fingertip (ball centre) frame in the sensor frame."""
    plant, fingertip = MakeArmPlant(scenario or Scenario())
    context = plant.CreateDefaultContext()
    return fingertip.CalcPose(context, plant.GetFrameByName(SENSOR_FRAME))


def GetToolMass() -> float:
    """Mass beyond the F/T weld (sensor body and finger), kg: a sensor at the flange reads
    m_tool a on top of the contact force whenever the tool accelerates."""
    plant = MultibodyPlant(0.0)
    (tool,) = _make_parser(plant).AddModels(url=TOOL_URL)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    return float(sum(plant.get_body(b).get_mass(context) for b in plant.GetBodyIndices(tool)))


def _pose_transform(pose: PlanarPose) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(pose.yaw), [pose.x, pose.y, 0.0])


def _setup_at(scenario: Scenario, pose: PlanarPose) -> TippingSetup:
    return derive_tipping_setup(
        scenario.object,
        _pose_transform(pose),
        push_direction_W=scenario.push_direction_W,
        push_height=scenario.push_height,
        table_z=scenario.table_top_z,
    )


def _with_object_pose(scenario: Scenario) -> Scenario:
    """A copy whose object_pose is filled in (pivot `pivot_distance` in front of the base)."""
    resolved = copy.deepcopy(scenario)
    if resolved.object_pose is None:
        at_origin = _setup_at(resolved, PlanarPose(yaw=resolved.push_yaw))
        base_xy = resolved.robot_base.GetDeterministicValue().translation()[:2]
        pivot_xy = base_xy + resolved.pivot_distance * resolved.push_direction_W[:2]
        x, y = pivot_xy - at_origin.pivot_point_W[:2]
        resolved.object_pose = PlanarPose(x=float(x), y=float(y), yaw=resolved.push_yaw)
    return resolved


def ResolveScenario(scenario: Scenario) -> Scenario:
    """A copy with the automatic fields filled: object_pose and q0 (the push-start pose)."""
    resolved = _with_object_pose(scenario)
    if resolved.q0 is None:
        if not resolved.start_gap > 0.0:
            raise UsageError(f"start_gap must be a positive length, got {resolved.start_gap}")
        resolved.q0 = PushStartConfiguration(resolved, standoff=resolved.start_gap).tolist()
    return resolved


def GetTippingSetup(scenario: Scenario) -> TippingSetup:
    """The object's tipping setup (pivot, d, pushed face...) at the scenario's pose."""
    resolved = _with_object_pose(scenario)
    return _setup_at(resolved, resolved.object_pose)


def PushOrientation(push_direction_W: np.ndarray) -> RotationMatrix:
    """R_WS of the sensor while pushing: tool axis (S z) along the push, S x pointing down."""
    yaw = np.arctan2(push_direction_W[1], push_direction_W[0])
    return RotationMatrix.MakeZRotation(yaw) @ X_FLANGE_SENSOR.rotation()


def SolveFingertipIK(
    plant: MultibodyPlant,
    fingertip_frame,
    p_WF: np.ndarray,
    R_WS: RotationMatrix,
    q_seed: np.ndarray,
    position_tol: float = 1e-5,
    orientation_tol: float = 1e-4,
) -> np.ndarray:
    """Joint angles (6,) putting the fingertip at p_WF with the sensor frame at R_WS.

    plant comes from MakeArmPlant. Raises UsageError when the pose is out of reach.
    """
    ik = InverseKinematics(plant)
    tol = np.full(3, position_tol)
    ik.AddPositionConstraint(
        fingertip_frame, np.zeros(3), plant.world_frame(), p_WF - tol, p_WF + tol
    )
    ik.AddOrientationConstraint(
        plant.world_frame(),
        R_WS,
        plant.GetFrameByName(SENSOR_FRAME),
        RotationMatrix(),
        orientation_tol,
    )
    q = ik.q()
    ik.prog().AddQuadraticErrorCost(np.eye(len(q)) * 1e-3, q_seed, q)
    ik.prog().SetInitialGuess(q, q_seed)
    result = Solve(ik.prog())
    if not result.is_success():
        raise UsageError(f"fingertip position {np.round(p_WF, 4)} m is out of the arm's reach")
    return result.GetSolution(q)


def PushStartConfiguration(
    scenario: Scenario, standoff: float = 0.01, q_seed: np.ndarray | None = None
) -> np.ndarray:
    """q with the finger horizontal along the push, its ball `standoff` m behind the face."""
    setup = GetTippingSetup(scenario)
    plant, fingertip = MakeArmPlant(scenario)
    p_WF = setup.p_W_near_face - (FINGERTIP_RADIUS + standoff) * setup.push_direction_W
    if q_seed is None:
        q_seed = NOMINAL_PUSH_SEED if scenario.q0 is None else scenario.q0
    seed = np.asarray(q_seed, dtype=float)
    return SolveFingertipIK(plant, fingertip, p_WF, PushOrientation(setup.push_direction_W), seed)


def TravelToTilt(setup: TippingSetup, theta: float) -> float:
    """Fingertip travel along the push from first contact until the object tilts by theta.

    Rigid geometry, flat near face: the contact starts `lever` behind the pivot (along the
    push) at height h above it, and the finger keeps that height while the face turns.
    """
    u = setup.push_direction_W
    lever = float((setup.pivot_point_W - setup.p_W_near_face) @ u)
    h = setup.push_height - setup.pivot_point_W[2]
    z_on_face = (h - lever * np.sin(theta)) / np.cos(theta)
    return float(-lever * np.cos(theta) + z_on_face * np.sin(theta) + lever)


@dataclass
class ScriptedPush:
    """An open-loop push (no force feedback) for tests, benchmarks and demos."""

    q_traj: PiecewisePolynomial  # the 6 joint angles over time
    t_move: float  # the finger starts moving (the sensor is tared before)
    t_contact: float  # nominal first contact
    t_end: float  # the finger stops


def PlanScriptedPush(
    scenario: Scenario,
    speed: float,
    theta_target: float,
    standoff: float = 0.01,
    t_hold: float = 0.3,
    step: float = 0.005,
) -> ScriptedPush:
    """Joint trajectory: hold at the start pose, then move the fingertip along the push at
    constant speed, height and orientation until the object should tilt by theta_target.

    The Cartesian line is solved with InverseKinematics every `step` metres and splined with
    continuous accelerations: corners at the knots would shake the tool, and its inertia
    shows up in the F/T reading.
    """
    scenario = ResolveScenario(scenario)
    setup = GetTippingSetup(scenario)
    plant, fingertip = MakeArmPlant(scenario)
    u = setup.push_direction_W
    R_WS = PushOrientation(u)
    p_start = setup.p_W_near_face - (FINGERTIP_RADIUS + standoff) * u
    travel = standoff + TravelToTilt(setup, theta_target)
    n = max(2, int(np.ceil(travel / step)) + 1)
    q = np.asarray(scenario.q0, dtype=float)
    times, knots = [], []
    for s in np.linspace(0.0, travel, n):
        q = SolveFingertipIK(plant, fingertip, p_start + s * u, R_WS, q)
        knots.append(q)
        times.append(t_hold + s / speed)
    knots = np.array(knots).T
    dt = times[1] - times[0]
    v_start, v_end = (knots[:, 1] - knots[:, 0]) / dt, (knots[:, -1] - knots[:, -2]) / dt
    q_traj = PiecewisePolynomial.FirstOrderHold([0.0, t_hold], knots[:, [0, 0]])
    q_traj.ConcatenateInTime(
        PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, knots, v_start, v_end)
    )
    t_end = times[-1]
    return ScriptedPush(q_traj, t_hold, t_hold + standoff / speed, t_end)


def CameraIntrinsics(camera: CameraConfig) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) in pixels of the simulated camera (square pixels, centred)."""
    info = CameraInfo(camera.width, camera.height, camera.fov_y)
    return info.focal_x(), info.focal_y(), info.center_x(), info.center_y()


def DefaultCameraPose(scenario: Scenario, p_W_target: np.ndarray) -> RigidTransform:
    """X_WC looking along the pivot axis at p_W_target from camera.distance (x right, y down)."""
    u = scenario.push_direction_W
    axis = np.cross([0.0, 0.0, 1.0], u)
    R_WC = RotationMatrix(np.column_stack([u, np.cross(axis, u), axis]))
    return RigidTransform(R_WC, p_W_target - scenario.camera.distance * axis)


class _BodyPoseSelector(LeafSystem):
    """Picks one body's X_WB out of the plant's body_poses output (a cheat port)."""

    def __init__(self, body_index: int):
        super().__init__()
        self._index = int(body_index)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareAbstractOutputPort(
            "pose", lambda: AbstractValue.Make(RigidTransform()), self._calc
        )

    def _calc(self, context, output) -> None:
        output.set_value(self._poses.Eval(context)[self._index])


def _set_pair_friction(scene_graph, plant, geometry_ids, target: float, other: float) -> None:
    """Give geometries the friction that, combined with `other`, yields `target`.

    Drake combines two coefficients as 2 a b / (a + b), so a = target b / (2 b - target).
    """
    if not 0 < target < 2 * other:
        raise UsageError(f"friction {target} is not reachable against an object mu of {other}")
    mu = target * other / (2 * other - target)
    _replace_proximity_property(
        scene_graph, plant, geometry_ids, "material", "coulomb_friction", CoulombFriction(mu, mu)
    )


def _set_mesh_resolution(scene_graph, plant, geometry_ids, hint: float) -> None:
    """Re-mesh compliant hydroelastic geometries at resolution `hint` (m): SceneGraph
    rebuilds a geometry's hydroelastic representation when its properties are replaced."""
    if not (np.isfinite(hint) and hint > 0):
        raise UsageError(f"fingertip_mesh_resolution must be a positive length, got {hint}")
    _replace_proximity_property(
        scene_graph, plant, geometry_ids, "hydroelastic", "resolution_hint", float(hint)
    )


def _replace_proximity_property(scene_graph, plant, geometry_ids, group, name, value) -> None:
    """Set one proximity property on the plant's geometries, keeping all the others."""
    inspector = scene_graph.model_inspector()
    for geometry_id in geometry_ids:
        props = inspector.GetProximityProperties(geometry_id)
        props.UpdateProperty(group, name, value)
        scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


# m: the resolution hint a plain SDF's round collision shapes get as rigid hydroelastic
# geometry; its rim (the pivot, on an upright cylinder) is a polygon this fine.
PLAIN_SDF_MESH_HINT = 0.003


def _complete_object_contact(scene_graph, plant, geometry_ids) -> None:
    """Give a plain SDF's collision geometry what the station's contact needs: a rigid
    hydroelastic representation where it declares none (Drake's point-contact fallback
    makes a flat face on the table chatter) and a friction where it declares none (the
    scenario's pair values replace it). An SDF that declares either keeps its own."""
    inspector = scene_graph.model_inspector()
    for geometry_id in geometry_ids:
        props = inspector.GetProximityProperties(geometry_id)
        changed = False
        if not props.HasProperty("hydroelastic", "compliance_type"):
            AddRigidHydroelasticProperties(PLAIN_SDF_MESH_HINT, props)
            changed = True
        if not props.HasProperty("material", "coulomb_friction"):
            props.AddProperty("material", "coulomb_friction", CoulombFriction(1.0, 1.0))
            changed = True
        if changed:
            scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


def _object_friction(scene_graph, geometry_ids) -> float:
    props = scene_graph.model_inspector().GetProximityProperties(geometry_ids[0])
    return props.GetProperty("material", "coulomb_friction").dynamic_friction()


def has_tag(sdf_path) -> bool:
    """Whether the object SDF carries an AprilTag visual (a visual named `*apriltag`)."""
    return _tag_position_in_object(sdf_path) is not None


def _tag_position_in_object(sdf_path) -> np.ndarray | None:
    """p_OT: where the object's `*apriltag` perception visual sits in its model frame O.

    The object is parsed on its own (a few ms) so that the camera pose is a function of the
    scenario alone: the trial's TagTilt needs the very X_WC the station renders from.
    None when the model has no such visual.
    """
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    (instance,) = _make_parser(plant).AddModels(str(sdf_path))
    (body_index,) = plant.GetBodyIndices(instance)
    body = plant.get_body(body_index)
    X_OB = plant.GetDefaultFloatingBaseBodyPose(body)
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(body_index)
    for geometry_id in inspector.GetGeometries(frame_id, Role.kPerception):
        if inspector.GetName(geometry_id).endswith("apriltag"):
            return X_OB.multiply(inspector.GetPoseInFrame(geometry_id).translation())
    return None


def _resting_object_pose(scenario: Scenario, geometry) -> RigidTransform:
    """X_WO at t = 0: the resolved planar pose, lowest collision point START_CLEARANCE above
    the table top."""
    X_WO = _pose_transform(scenario.object_pose)
    z = scenario.table_top_z - resting_offset_z(geometry) + START_CLEARANCE
    X_WO.set_translation([X_WO.translation()[0], X_WO.translation()[1], z])
    return X_WO


def CameraPoseOf(scenario: Scenario) -> RigidTransform:
    """X_WC of camera0 as MakeStation places it: scenario.camera.X_WC when given, otherwise
    DefaultCameraPose aimed at the object's tag (its CoM when it has no `*apriltag` visual).

    Whoever interprets camera0's images (TagTilt's pivot axis in the camera frame) must use
    this same pose, so it is computed here once, from the scenario alone.
    """
    if scenario.camera.X_WC is not None:
        return scenario.camera.X_WC.GetDeterministicValue()
    scenario = _with_object_pose(scenario)
    _, sdf_path, _ = resolve_object(scenario.object)
    geometry = load_object_geometry(sdf_path)
    p_OT = _tag_position_in_object(sdf_path)
    X_WO = _resting_object_pose(scenario, geometry)
    return DefaultCameraPose(scenario, X_WO.multiply(geometry.p_OCm if p_OT is None else p_OT))


def _validate_camera(camera: CameraConfig) -> None:
    if camera.renderer not in CAMERA_RENDERERS:
        raise UsageError(
            f"camera.renderer must be one of {', '.join(CAMERA_RENDERERS)}, got {camera.renderer!r}"
        )
    if not camera.rate_hz > 0:
        raise UsageError(f"camera.rate_hz must be positive, got {camera.rate_hz}")
    delay, period = camera.output_delay_s(), 1.0 / camera.rate_hz
    low_ok = delay > 0 if camera.renderer == "process" else delay >= 0
    if not (low_ok and delay < period):
        bound = "(0" if camera.renderer == "process" else "[0"
        raise UsageError(
            f"camera.output_delay must be in {bound}, 1/rate_hz = {period:.4f}) s for the "
            f"{camera.renderer} renderer, got {delay}"
        )


def _add_camera(builder, plant, scene_graph, scenario: Scenario) -> None:
    """camera0: exports camera0.rgb_image and camera0.image_time (CameraConfig's timing).

    scenario must be resolved (the process renderer's worker rebuilds the scene from it).
    """
    camera = scenario.camera
    _validate_camera(camera)
    period, delay = 1.0 / camera.rate_hz, camera.output_delay_s()
    if camera.renderer == "process":
        sensor = builder.AddNamedSystem(
            "camera0",
            ProcessCamera(
                yaml_dump_typed(scenario),
                camera.width,
                camera.height,
                plant.num_positions(),
                plant.num_velocities(),
                rate_hz=camera.rate_hz,
                output_delay=delay,
            ),
        )
        builder.Connect(plant.get_state_output_port(), sensor.GetInputPort("plant_state"))
        builder.ExportOutput(sensor.GetOutputPort("rgb_image"), "camera0.rgb_image")
        builder.ExportOutput(sensor.GetOutputPort("image_time"), "camera0.image_time")
        return
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore(
        RENDERER,
        CameraInfo(camera.width, camera.height, camera.fov_y),
        ClippingRange(0.05, 5.0),
        RigidTransform(),
    )
    sensor = RgbdSensor(
        scene_graph.world_frame_id(),
        CameraPoseOf(scenario),
        ColorRenderCamera(core, False),
        DepthRenderCamera(core, DepthRange(0.06, 4.9)),
    )
    # RgbdSensorDiscrete renders colour, depth and labels on every tick whether used or
    # not; a hold on the colour port alone renders only what the tag tracker reads (a
    # third less rendering per frame, measured).
    rgbd = builder.AddNamedSystem("camera0", sensor)
    builder.Connect(scene_graph.get_query_output_port(), rgbd.query_object_input_port())
    hold = builder.AddNamedSystem(
        "camera0_hold",
        ZeroOrderHold(period, AbstractValue.Make(ImageRgba8U(camera.width, camera.height))),
    )
    builder.Connect(rgbd.color_image_output_port(), hold.get_input_port())
    image = hold.get_output_port()
    if delay > 0:
        # The latency: a second hold republishes each frame output_delay after its capture
        # (empty before the first one, as the process renderer's output).
        latency = builder.AddNamedSystem(
            "camera0_latency",
            ZeroOrderHold(period, AbstractValue.Make(ImageRgba8U(0, 0)), delay),
        )
        builder.Connect(image, latency.get_input_port())
        image = latency.get_output_port()
    clock = builder.AddNamedSystem("camera0_time", CaptureTime(camera.rate_hz, delay))
    builder.ExportOutput(image, "camera0.rgb_image")
    builder.ExportOutput(clock.get_output_port(), "camera0.image_time")


def MakeStation(scenario: Scenario, meshcat=None, hardware: bool = False) -> Diagram:
    """The station Diagram (ports in the module docstring): simulated, or with
    hardware=True the real arm and F/T sensor of scenario.hardware
    (tipdrake.hardware.station: building it opens the EGM port, and
    ShutdownHardwareStation must follow). The camera of the real rig is the tilt source's
    (tipdrake.hardware.run), so the hardware station has no camera0 ports.

    The scenario's automatic fields (object_pose, q0) are filled by ResolveScenario; the
    arm starts at q0, so command q0 at t = 0 for a still start.
    meshcat: a pydrake Meshcat to visualize into (a MeshcatVisualizer named
    "meshcat_visualizer" is added; see tipdrake.replay for recording).
    """
    if hardware:
        return MakeHardwareStation(scenario.hardware)
    scenario = ResolveScenario(scenario)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant, builder)
    if plant.time_step() <= 0:
        raise UsageError("the station needs a discrete plant (plant.time_step > 0)")
    if scenario.plant.discrete_contact_approximation == "tamsi":
        raise UsageError("TAMSI ignores the arm's in-plant PD gains: use sap or lagged")
    parser = _make_parser(plant)
    arm, tool, weld = _add_arm_and_tool(plant, parser, scenario.robot_base.GetDeterministicValue())

    (table,) = parser.AddModels(url=TABLE_URL)
    c = scenario.table_center
    X_WT = RigidTransform(RotationMatrix.MakeZRotation(c.yaw), [c.x, c.y, scenario.table_top_z])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table", table), X_WT)

    name, sdf_path, _ = resolve_object(scenario.object)
    geometry = load_object_geometry(sdf_path)
    (obj,) = parser.AddModels(str(sdf_path))
    plant.RenameModelInstance(obj, OBJECT_MODEL)
    (object_body_index,) = plant.GetBodyIndices(obj)
    object_body = plant.get_body(object_body_index)
    X_OB = plant.GetDefaultFloatingBaseBodyPose(object_body)
    X_WO = _resting_object_pose(scenario, geometry)
    plant.SetDefaultFloatingBaseBodyPose(object_body, X_WO @ X_OB)

    object_geometries = plant.GetCollisionGeometriesForBody(object_body)
    if not object_geometries:
        raise UsageError(f"{sdf_path}: the object has no collision geometry to push on")
    _complete_object_contact(scene_graph, plant, object_geometries)
    mu_object = _object_friction(scene_graph, object_geometries)
    table_geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table", table))
    finger_geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("finger", tool))
    _set_pair_friction(scene_graph, plant, table_geometries, scenario.table_friction, mu_object)
    _set_pair_friction(
        scene_graph, plant, finger_geometries, scenario.fingertip_friction, mu_object
    )
    if scenario.fingertip_mesh_resolution is not None:
        _set_mesh_resolution(
            scene_graph, plant, finger_geometries, scenario.fingertip_mesh_resolution
        )
    robot_bodies = [plant.get_body(i) for m in (arm, tool) for i in plant.GetBodyIndices(m)]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(robot_bodies))
    )
    plant.Finalize()
    q0 = np.asarray(scenario.q0, dtype=float)
    if q0.shape != (6,):
        raise UsageError(f"scenario q0 needs 6 joint angles, got {len(scenario.q0)}")
    plant.SetDefaultPositions(arm, q0)

    interpolator = builder.AddNamedSystem(
        "irb120_desired_state",
        StateInterpolatorWithDiscreteDerivative(6, plant.time_step(), True),
    )
    builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.ExportInput(interpolator.get_input_port(), "irb120.position")
    demux = builder.AddNamedSystem("irb120_state_demux", Demultiplexer([6, 6]))
    builder.Connect(plant.get_state_output_port(arm), demux.get_input_port())
    builder.ExportOutput(demux.get_output_port(0), "irb120.position_measured")
    builder.ExportOutput(demux.get_output_port(1), "irb120.velocity_estimated")
    builder.ExportOutput(plant.get_state_output_port(arm), "irb120.state")

    cfg = scenario.ft_sensor
    ft = builder.AddNamedSystem(
        "ft_sensor", FtSensor(int(weld.index()), cfg.rate_hz, cfg.noise_config(), cfg.seed)
    )
    builder.Connect(plant.get_reaction_forces_output_port(), ft.GetInputPort("reaction_forces"))
    builder.ExportInput(ft.GetInputPort("tare"), "ft_sensor.tare")
    builder.ExportOutput(ft.GetOutputPort("wrench"), "ft_sensor.wrench")
    builder.ExportOutput(ft.GetOutputPort("wrench_true"), "ft_sensor.wrench_true")
    for name in ("irb120.egm_fault", "ft_sensor.stale"):
        healthy = builder.AddNamedSystem(name.replace(".", "_"), ConstantVectorSource([0.0]))
        builder.ExportOutput(healthy.get_output_port(), name)

    selector = builder.AddNamedSystem("object_pose", _BodyPoseSelector(object_body_index))
    builder.Connect(plant.get_body_poses_output_port(), selector.get_input_port())
    builder.ExportOutput(selector.get_output_port(), "object.pose")
    builder.ExportOutput(plant.get_state_output_port(obj), "object.state")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")

    if scenario.camera.enabled:
        _add_camera(builder, plant, scene_graph, scenario)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat).set_name("meshcat_visualizer")
    diagram = builder.Build()
    diagram.set_name(f"tipdrake_station_{name}")
    return diagram
