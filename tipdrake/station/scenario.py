"""The station's scenario schema: one experiment's arm, table, object, sensors and camera,
loaded from YAML with pydrake.common.yaml (LoadScenario), so that a scenario file names
every choice and the code keeps no hidden ones.
"""

import copy
import dataclasses
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import (
    MultibodyPlantConfig,
)

from tipdrake.errors import UsageError
from tipdrake.hardware.config import HardwareConfig
from tipdrake.noise import WrenchNoiseConfig
from tipdrake.objects import load_object_geometry, resolve_object
from tipdrake.station.directives import ReadStationDirectives, upright_yaw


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
    hardware: the real rig (tipdrake.hardware.config.HardwareConfig: EGM, Net F/T, tilt
    source, tool mass, limits, the run's eta and controller), which `tipdrake run` and
    MakeStation(..., hardware=True) use; unused in simulation.
    directives: more models for the simulated scene in Drake's model-directive form
    (fixtures, clutter, a camera mount), added after the arm, tool, table and object, with
    package://tipdrake_models/ resolvable; their contact properties are their own.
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
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    directives: list[ModelDirective] = field(default_factory=list)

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
    source = filename if filename is not None else "scenario data"
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=filename, data=data, defaults=defaults)
    except (RuntimeError, ValueError, TypeError) as e:
        raise UsageError(f"{source}: bad scenario ({str(e).splitlines()[0]})") from None
    try:
        return WithStationFields(scenario)
    except UsageError as e:
        raise UsageError(f"{source}: {e}") from None


def WithStationFields(scenario: Scenario) -> Scenario:
    """The scenario with the station's models that its directives spell (the arm's base,
    the table, the object and its pose) moved into the named fields, and the directives
    left with the scene's other models (tipdrake.station.directives). The object's
    height is the table's: it stands on the table whatever z its pose gives."""
    found = ReadStationDirectives(scenario.directives)
    if len(found.others) == len(scenario.directives):
        return scenario
    scenario = copy.deepcopy(scenario)
    scenario.directives = found.others
    if found.robot_base is not None:
        scenario.robot_base = found.robot_base
    if found.table is not None:
        x, y, yaw, scenario.table_top_z = found.table
        scenario.table_center = PlanarPose(x=x, y=y, yaw=yaw)
    if found.object is not None:
        scenario.object = found.object
        scenario.object_pose = None
    if found.object_pose is not None:
        _, sdf_path, _ = resolve_object(scenario.object)
        X_WO = found.object_pose @ load_object_geometry(sdf_path).X_OB.inverse()
        yaw = upright_yaw(X_WO, "the object")
        x, y, _ = X_WO.translation()
        scenario.object_pose = PlanarPose(x=float(x), y=float(y), yaw=yaw)
    return scenario
