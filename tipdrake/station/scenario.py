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
from pydrake.geometry import RenderEngineVtkParams
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import (
    MultibodyPlantConfig,
)
from pydrake.systems.sensors import CameraConfig as DrakeCameraConfig
from pydrake.visualization import VisualizationConfig

from tipdrake.errors import UsageError
from tipdrake.hardware.config import EgmDriver, HardwareConfig, NetFtSensorDriver
from tipdrake.noise import WrenchNoiseConfig
from tipdrake.objects import load_object_geometry, resolve_object
from tipdrake.station.directives import (
    ARM_MODEL,
    TOOL_MODEL,
    ReadStationDirectives,
    upright_yaw,
)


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
CAMERA_NAME = "camera0"
RENDER_ENGINE = "vtk"
CLIPPING = (0.05, 5.0)  # m, near and far: the colour camera's
DEPTH_RANGE = (0.06, 4.9)  # m: inside CLIPPING, as CameraConfig requires (depth is unused)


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

    def to_drake(self, X_WC: RigidTransform) -> DrakeCameraConfig:
        """camera0 as Drake's CameraConfig, posed at X_WC: the station makes its render
        cameras with CameraConfig.MakeCameras, so the intrinsics are Drake's own."""
        return DrakeCameraConfig(
            name=CAMERA_NAME,
            width=self.width,
            height=self.height,
            focal=DrakeCameraConfig.FovDegrees(y=float(np.degrees(self.fov_y))),
            clipping_near=CLIPPING[0],
            clipping_far=CLIPPING[1],
            z_near=DEPTH_RANGE[0],
            z_far=DEPTH_RANGE[1],
            X_PB=Transform(X_WC),
            renderer_name=RENDER_ENGINE,
            renderer_class=RenderEngineVtkParams(),
            fps=self.rate_hz,
            output_delay=self.output_delay_s(),
        )

    @classmethod
    def from_drake(cls, config: DrakeCameraConfig, renderer: str, distance: float):
        """camera0 from Drake's CameraConfig (a scenario's `cameras: {camera0: ...}`).

        The tag tracker reads colour from a centred pinhole with square pixels, rendered
        with VTK from frame 0 on: a config that asks for anything else (depth or label
        images, an off-centre principal point, a capture offset, another renderer) is bad
        input rather than a camera silently different from the one asked for.
        """
        where = f"cameras.{CAMERA_NAME}"
        default = DrakeCameraConfig()
        if not config.rgb or config.depth or config.label:
            raise UsageError(f"{where}: camera0 renders colour only (rgb: true, no depth/label)")
        if config.center_x is not None or config.center_y is not None:
            raise UsageError(f"{where}: the principal point is the image centre (no center_x/y)")
        if abs(config.focal_x() - config.focal_y()) > 1e-9 * config.focal_y():
            raise UsageError(f"{where}: pixels are square (focal x and y must agree)")
        if config.capture_offset != 0.0:
            raise UsageError(f"{where}: frames are captured from t = 0 (capture_offset 0)")
        if config.renderer_class not in ("", "RenderEngineVtk") and not isinstance(
            config.renderer_class, RenderEngineVtkParams
        ):
            raise UsageError(f"{where}: camera0 renders with VTK (renderer_class)")
        if config.X_PB.base_frame not in (None, "", "world"):
            raise UsageError(f"{where}: X_PB is in world (base_frame)")
        for name in ("background", "clipping_near", "clipping_far", "z_near", "z_far"):
            if getattr(config, name) != getattr(default, name):
                raise UsageError(f"{where}: {name} is the station's, not configurable")
        X_WC = config.X_PB.GetDeterministicValue() @ config.X_BC.GetDeterministicValue()
        return cls(
            enabled=True,
            width=config.width,
            height=config.height,
            fov_y=float(2.0 * np.arctan(config.height / 2.0 / config.focal_y())),
            rate_hz=config.fps,
            distance=distance,
            X_WC=Transform(X_WC),
            renderer=renderer,
            output_delay=config.output_delay,
        )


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


def _default_visualization() -> VisualizationConfig:
    # The illustration alone: a replay records whatever is published, and proximity
    # geometry, inertia ellipsoids and contact forces would hide the object in it.
    return VisualizationConfig(
        publish_proximity=False, publish_inertia=False, publish_contacts=False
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
    package://tipdrake_models/ resolvable; their contact properties are their own. They
    may also spell the arm, tool, table and object (tipdrake.station.directives).
    model_drivers: the rig's links in Drake hardware_sim's spelling, `irb120: !EgmDriver`
    and `tool: !NetFtSensorDriver`, read into `hardware` at load; a simulation does not
    open them (the plant stands in for the arm, ft_sensor for the sensor).
    cameras: camera0 as Drake's CameraConfig (`cameras: {camera0: {...}}`), read into
    `camera` at load (CameraConfig.from_drake; camera.renderer and distance still apply).
    visualization: Drake's VisualizationConfig, applied (ApplyVisualizationConfig) when the
    station gets a Meshcat; its lcm_bus is opted out of LCM, so nothing reaches a network.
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
    model_drivers: dict[str, EgmDriver | NetFtSensorDriver] = field(default_factory=dict)
    cameras: dict[str, DrakeCameraConfig] = field(default_factory=dict)
    visualization: VisualizationConfig = field(default_factory=_default_visualization)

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
    the table, the object and its pose) moved into the named fields, the directives left
    with the scene's other models (tipdrake.station.directives), its model_drivers moved
    into `hardware` and its cameras into `camera`. The object's height is the table's: it
    stands on the table whatever z its pose gives."""
    found = ReadStationDirectives(scenario.directives)
    if (
        len(found.others) == len(scenario.directives)
        and not scenario.model_drivers
        and not scenario.cameras
    ):
        return scenario
    scenario = copy.deepcopy(scenario)
    scenario.directives = found.others
    drivers = {ARM_MODEL: EgmDriver, TOOL_MODEL: NetFtSensorDriver}
    for name, driver in scenario.model_drivers.items():
        if not isinstance(driver, drivers.get(name, ())):
            raise UsageError(
                f"model_drivers: no !{type(driver).__name__} for {name!r}: the station drives"
                " irb120 with !EgmDriver and the tool's F/T sensor with !NetFtSensorDriver"
            )
        driver.apply_to(scenario.hardware)
    scenario.model_drivers = {}
    for name, config in scenario.cameras.items():
        if name != CAMERA_NAME:
            raise UsageError(f"cameras: the station has one camera, {CAMERA_NAME}, not {name!r}")
        camera = scenario.camera
        scenario.camera = CameraConfig.from_drake(config, camera.renderer, camera.distance)
    scenario.cameras = {}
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
