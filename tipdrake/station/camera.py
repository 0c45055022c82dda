"""camera0: where it looks (along the pivot axis, at the object's tag), the tag plate the
station adds where the model has none facing it, and how it renders.

Drake's RgbdSensor renders on the simulation's thread ("inline"); the "process" renderer
(tipdrake.systems.parallel_camera) exists because rendering there would stall the 1 kHz
plant, and a worker process on another core renders in parallel with the same schedule.
"""

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import (
    Box,
    GeometryInstance,
    MakePhongIllustrationProperties,
    MakeRenderEngineVtk,
    PerceptionProperties,
    Rgba,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import (
    MultibodyPlant,
)
from pydrake.systems.primitives import (
    ZeroOrderHold,
)
from pydrake.systems.sensors import ImageRgba8U, RgbdSensor

from tipdrake.errors import UsageError
from tipdrake.objects import (
    TAG_PLATE,
    TippingSetup,
    camera_tag_pose,
    load_object_geometry,
    models_dir,
    resolve_object,
)
from tipdrake.station.arm import make_parser
from tipdrake.station.placement import GetTippingSetup, resting_object_pose, with_object_pose
from tipdrake.station.scenario import CAMERA_RENDERERS, CameraConfig, Scenario
from tipdrake.systems.parallel_camera import CaptureTime, ProcessCamera

TAG_TEXTURE = "tag36h11_0.png"  # in models/objects: the catalogue tags' image (TAG_ID)


def CameraIntrinsics(camera: CameraConfig) -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) in pixels of the simulated camera (square pixels, centred)."""
    info = camera.to_drake(RigidTransform()).MakeCameras()[0].core().intrinsics()
    return info.focal_x(), info.focal_y(), info.center_x(), info.center_y()


# m: a camera this much farther from the robot base on one side of the object is on the
# better side; closer than that, the view along +pivot axis (the catalogue tags') is kept.
SIDE_TIE = 0.05


def camera_view_axis(scenario: Scenario, setup: TippingSetup | None = None) -> np.ndarray:
    """The direction camera0 looks along: the pivot axis, from the object's side farther
    from the robot base (the arm reaches the object from the base and would block the
    near side's view), along +pivot axis on a near tie. setup: the scenario's, if known."""
    setup = setup or GetTippingSetup(with_object_pose(scenario))
    axis = np.asarray(setup.pivot_axis_W, dtype=float)
    base = scenario.robot_base.GetDeterministicValue().translation()[:2]
    p = np.asarray(setup.com_xy_W, dtype=float)
    reach = [np.linalg.norm(p - s * scenario.camera.distance * axis[:2] - base) for s in (1, -1)]
    return -axis if reach[1] > reach[0] + SIDE_TIE else axis


def DefaultCameraPose(scenario: Scenario, p_W_target: np.ndarray) -> RigidTransform:
    """X_WC looking along the pivot axis (camera_view_axis) at p_W_target from
    camera.distance, image x along the push seen from that side, y down."""
    view = camera_view_axis(scenario)
    side = float(np.sign(view @ np.cross([0.0, 0.0, 1.0], scenario.push_direction_W)))
    u = np.asarray(scenario.push_direction_W, dtype=float)
    R_WC = RotationMatrix(np.column_stack([side * u / np.linalg.norm(u), [0, 0, -1.0], view]))
    return RigidTransform(R_WC, p_W_target - scenario.camera.distance * view)


def own_tag_pose(sdf_path) -> RigidTransform | None:
    """X_OT: where the object's `*apriltag` perception visual sits in its model frame O.

    The object is parsed on its own (a few ms) so that the camera pose is a function of the
    scenario alone: the trial's TagTilt needs the very X_WC the station renders from.
    None when the model has no such visual. A parse is kept per file version (path, size,
    modification time): a trial asks for it from the station, its camera and its TagTilt.
    """
    path = Path(sdf_path).resolve()
    stat = path.stat()
    return _own_tag_pose(path, stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=32)
def _own_tag_pose(sdf_path: Path, size: int, mtime_ns: int) -> RigidTransform | None:
    # size and mtime_ns only key the cache: an edited file is parsed again.
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    (instance,) = make_parser(plant).AddModels(str(sdf_path))
    (body_index,) = plant.GetBodyIndices(instance)
    body = plant.get_body(body_index)
    X_OB = plant.GetDefaultFloatingBaseBodyPose(body)
    inspector = scene_graph.model_inspector()
    frame_id = plant.GetBodyFrameIdOrThrow(body_index)
    for geometry_id in inspector.GetGeometries(frame_id, Role.kPerception):
        if inspector.GetName(geometry_id).endswith("apriltag"):
            return X_OB @ inspector.GetPoseInFrame(geometry_id)
    return None


@dataclass(frozen=True)
class CameraTag:
    """The tag camera0 looks at: X_OT in the object's model frame, and whether the station
    adds it (the model's own tag does not face the camera, or the model has none)."""

    X_OT: RigidTransform
    added: bool


# The model's own tag serves when its plate normal is this close to the camera axis.
FACING_COS = np.cos(np.radians(10.0))


def camera_tag(scenario: Scenario) -> CameraTag | None:
    """The tag that camera0, looking along the pivot axis, sees: the model's own where it
    faces the camera, else a plate the station adds on the camera-side face
    (objects.camera_tag_pose), so any SDF and any push direction can be watched. None when
    neither exists (the line of sight misses the object, or it is too low for a plate).
    """
    scenario = with_object_pose(scenario)
    _, sdf_path, _ = resolve_object(scenario.object)
    geometry = load_object_geometry(sdf_path)
    X_WO = resting_object_pose(scenario, geometry)
    setup = GetTippingSetup(scenario)
    view = camera_view_axis(scenario, setup)
    X_OT = own_tag_pose(sdf_path)
    if X_OT is not None:
        # The plate's normal is its thin axis: y in the catalogue tags' frame.
        n_W = X_WO.rotation().multiply(X_OT.rotation().col(1))
        p_WT = X_WO.multiply(X_OT.translation())
        toward_camera = (p_WT - X_WO.multiply(geometry.p_OCm)) @ view < 0
        if abs(n_W @ view) > FACING_COS and toward_camera:
            return CameraTag(X_OT, added=False)
    X_OT = camera_tag_pose(setup, X_WO, scenario.object, view)
    return None if X_OT is None else CameraTag(X_OT, added=True)


def CameraPoseOf(scenario: Scenario) -> RigidTransform:
    """X_WC of camera0 as MakeStation places it: scenario.camera.X_WC when given, otherwise
    DefaultCameraPose aimed at the tag camera0 sees (camera_tag; the CoM when there is none).

    Whoever interprets camera0's images (TagTilt's pivot axis in the camera frame) must use
    this same pose, so it is computed here once, from the scenario alone.
    """
    if scenario.camera.X_WC is not None:
        return scenario.camera.X_WC.GetDeterministicValue()
    scenario = with_object_pose(scenario)
    _, sdf_path, _ = resolve_object(scenario.object)
    geometry = load_object_geometry(sdf_path)
    tag = camera_tag(scenario)
    X_WO = resting_object_pose(scenario, geometry)
    p_OT = geometry.p_OCm if tag is None else tag.X_OT.translation()
    return DefaultCameraPose(scenario, X_WO.multiply(p_OT))


def add_camera_tag(plant, body, X_OB: RigidTransform, tag: CameraTag) -> None:
    """Register the station's tag plate on the object body: the tag36h11 texture for the
    camera, and a dark stand-in for Meshcat (which shows no textures), as the catalogue
    models carry theirs."""
    shape = Box(*TAG_PLATE)
    X_BT = X_OB.inverse() @ tag.X_OT
    seen = GeometryInstance(X_BT, shape, "station_apriltag")
    perception = PerceptionProperties()
    perception.AddProperty("phong", "diffuse", Rgba(1, 1, 1, 1))
    perception.AddProperty("phong", "diffuse_map", str(models_dir() / "objects" / TAG_TEXTURE))
    seen.set_perception_properties(perception)
    plant.RegisterVisualGeometry(body, seen)
    marker = GeometryInstance(X_BT, shape, "station_apriltag_marker")
    marker.set_illustration_properties(MakePhongIllustrationProperties([0.05, 0.05, 0.05, 1]))
    plant.RegisterVisualGeometry(body, marker)


def validate_camera(camera: CameraConfig) -> None:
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


def add_camera(builder, plant, scene_graph, scenario: Scenario) -> None:
    """camera0: exports camera0.rgb_image and camera0.image_time (CameraConfig's timing).

    Its render cameras come from Drake's CameraConfig (CameraConfig.to_drake, MakeCameras).
    Not ApplyCameraConfig: with a latency it builds RgbdSensorAsync, whose render thread
    fails here (eglMakeCurrent), and it always adds an LCM image publisher.
    scenario must be resolved (the process renderer's worker rebuilds the scene from it).
    """
    camera = scenario.camera
    validate_camera(camera)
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
    X_WC = CameraPoseOf(scenario)
    config = camera.to_drake(X_WC)
    scene_graph.AddRenderer(config.renderer_name, MakeRenderEngineVtk(config.renderer_class))
    color, depth = config.MakeCameras()
    sensor = RgbdSensor(scene_graph.world_frame_id(), X_WC, color, depth)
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
