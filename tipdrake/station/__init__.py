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

The package, one concern per module: scenario (the YAML schema), directives (the arm, tool,
table and object as Drake model directives), arm (the arm-only plant and IK), placement
(object pose, push start, tipping setup), scripted_push (open-loop pushes), camera
(camera0), contact (friction and contact properties) and build (MakeStation). The names
below are the station's API; import them from here.
"""

from tipdrake.station.arm import (
    FINGERTIP_FRAME,
    FINGERTIP_RADIUS,
    SENSOR_FRAME,
    GetSensorToFingertip,
    GetToolMass,
    MakeArmPlant,
    PushOrientation,
    SolveFingertipIK,
)
from tipdrake.station.build import CHEAT_PORTS, MakeStation, StationDirectives
from tipdrake.station.camera import (
    CameraIntrinsics,
    CameraPoseOf,
    CameraTag,
    DefaultCameraPose,
    camera_tag,
)
from tipdrake.station.directives import STATION_MODELS, X_FLANGE_SENSOR
from tipdrake.station.placement import GetTippingSetup, PushStartConfiguration, ResolveScenario
from tipdrake.station.scenario import (
    CAMERA_RENDERERS,
    CameraConfig,
    FtSensorConfig,
    LoadScenario,
    PlanarPose,
    Scenario,
)
from tipdrake.station.scripted_push import PlanScriptedPush, ScriptedPush, TravelToTilt

__all__ = [
    "CAMERA_RENDERERS",
    "CHEAT_PORTS",
    "STATION_MODELS",
    "StationDirectives",
    "CameraConfig",
    "CameraIntrinsics",
    "CameraPoseOf",
    "DefaultCameraPose",
    "FINGERTIP_FRAME",
    "FINGERTIP_RADIUS",
    "FtSensorConfig",
    "GetSensorToFingertip",
    "GetTippingSetup",
    "GetToolMass",
    "LoadScenario",
    "MakeArmPlant",
    "MakeStation",
    "PlanScriptedPush",
    "PlanarPose",
    "PushOrientation",
    "PushStartConfiguration",
    "ResolveScenario",
    "SENSOR_FRAME",
    "Scenario",
    "ScriptedPush",
    "SolveFingertipIK",
    "TravelToTilt",
    "X_FLANGE_SENSOR",
    "CameraTag",
    "camera_tag",
]
