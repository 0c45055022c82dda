"""MakeStation: the station Diagram from a scenario, simulated or the real rig's (the ports
are listed in tipdrake.station's docstring).

Why the choices: the arm is position controlled by in-plant PD (needs SAP or lagged),
fed through a StateInterpolatorWithDiscreteDerivative so the input is positions only, like
EGM. Gravity is off on the arm (a real IRB120 compensates its own weight) but on for the
tool, so the untared sensor sees the tool weight as the real one does. Objects are rigid
hydroelastic on a compliant slab (pivot edge barely sinks) and start 1e-6 m above it (a
rigid face flush with a compliant one aborts Drake).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import CollisionFilterDeclaration
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import ModelDirective, ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import (
    AddMultibodyPlant,
)
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import ApplyLcmBusConfig
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    StateInterpolatorWithDiscreteDerivative,
)
from pydrake.visualization import ApplyVisualizationConfig

from tipdrake.errors import UsageError
from tipdrake.hardware.station import MakeHardwareStation
from tipdrake.objects import load_object_geometry, resolve_object
from tipdrake.station.arm import drive_arm, make_parser
from tipdrake.station.camera import add_camera, add_camera_tag, camera_tag
from tipdrake.station.contact import (
    complete_object_contact,
    object_friction,
    set_mesh_resolution,
    set_pair_friction,
)
from tipdrake.station.directives import (
    ARM_MODEL,
    OBJECT_MODEL,
    TABLE_MODEL,
    TOOL_MODEL,
    ArmDirectives,
    ObjectDirective,
    TableDirectives,
)
from tipdrake.station.placement import ResolveScenario, resting_object_pose, with_object_pose
from tipdrake.station.scenario import Scenario
from tipdrake.systems.ft_sensor import FtSensor

CHEAT_PORTS = (
    "object.pose",
    "object.state",
    "contact_results",
    "ft_sensor.wrench_true",
    "irb120.state",
)


def StationDirectives(scenario: Scenario) -> list[ModelDirective]:
    """The whole scene as Drake model directives, which MakeStation builds from: the arm
    and tool at robot_base, the table at table_center, the object at rest on the table
    (its lowest point START_CLEARANCE above it), then the scenario's own directives."""
    scenario = with_object_pose(scenario)
    c = scenario.table_center
    X_WT = RigidTransform(RotationMatrix.MakeZRotation(c.yaw), [c.x, c.y, scenario.table_top_z])
    _, sdf_path, _ = resolve_object(scenario.object)
    geometry = load_object_geometry(sdf_path)
    X_WB = resting_object_pose(scenario, geometry) @ geometry.X_OB
    return [
        *ArmDirectives(scenario.robot_base.GetDeterministicValue()),
        *TableDirectives(X_WT),
        ObjectDirective(scenario.object, geometry.body_name, X_WB),
        *scenario.directives,
    ]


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


def MakeStation(scenario: Scenario, meshcat=None, hardware: bool = False) -> Diagram:
    """The station Diagram (ports in the module docstring): simulated, or with
    hardware=True the real arm and F/T sensor of scenario.hardware
    (tipdrake.hardware.station: building it opens the EGM port, and
    ShutdownHardwareStation must follow). The camera of the real rig is the tilt source's
    (tipdrake.hardware.run), so the hardware station has no camera0 ports.

    The scenario's automatic fields (object_pose, q0) are filled by ResolveScenario; the
    arm starts at q0, so command q0 at t = 0 for a still start.
    meshcat: a pydrake Meshcat to visualize into, as scenario.visualization says (see
    tipdrake.replay for recording).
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
    parser = make_parser(plant)
    ProcessModelDirectives(ModelDirectives(directives=StationDirectives(scenario)), plant, parser)
    weld = drive_arm(plant)
    arm, tool = (plant.GetModelInstanceByName(n) for n in (ARM_MODEL, TOOL_MODEL))
    table, obj = (plant.GetModelInstanceByName(n) for n in (TABLE_MODEL, OBJECT_MODEL))
    (object_body_index,) = plant.GetBodyIndices(obj)
    object_body = plant.get_body(object_body_index)
    name, sdf_path, _ = resolve_object(scenario.object)
    X_OB = load_object_geometry(sdf_path).X_OB

    if scenario.camera.enabled:
        tag = camera_tag(scenario)
        if tag is not None and tag.added:
            add_camera_tag(plant, object_body, X_OB, tag)
    object_geometries = plant.GetCollisionGeometriesForBody(object_body)
    if not object_geometries:
        raise UsageError(f"{sdf_path}: the object has no collision geometry to push on")
    complete_object_contact(scene_graph, plant, object_geometries)
    mu_object = object_friction(scene_graph, object_geometries)
    table_geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table", table))
    finger_geometries = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("finger", tool))
    set_pair_friction(scene_graph, plant, table_geometries, scenario.table_friction, mu_object)
    set_pair_friction(scene_graph, plant, finger_geometries, scenario.fingertip_friction, mu_object)
    if scenario.fingertip_mesh_resolution is not None:
        set_mesh_resolution(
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
        add_camera(builder, plant, scene_graph, scenario)
    if meshcat is not None:
        # The "default" bus opted out of LCM (no transport, nothing pumped): the station
        # publishes to Meshcat alone.
        buses = ApplyLcmBusConfig({scenario.visualization.lcm_bus: None}, builder)
        ApplyVisualizationConfig(scenario.visualization, builder, lcm_buses=buses, meshcat=meshcat)
    diagram = builder.Build()
    diagram.set_name(f"tipdrake_station_{name}")
    return diagram
