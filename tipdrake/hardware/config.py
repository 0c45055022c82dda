"""The hardware section of a scenario: what `tipdrake run` needs beyond the scene.

A Scenario (tipdrake.station.scenario) describes the experiment for simulation and the
real rig alike: robot base, object and its pose, push, q0, friction. Its `hardware:`
section, HardwareConfig, adds the rig: the EGM and Net F/T links (HardwareStationConfig,
which MakeStation(..., hardware=True) builds from), the tilt source, the tool mass, the
limits the run checks, and the run's eta and controller. One schema for both means the
object a dry run pushes is the object the simulation pushed.

No `from __future__ import annotations`: pydrake's yaml loader reads these dataclasses'
annotations as real types.
"""

import math
from dataclasses import dataclass, field

from pydrake.common.schema import Transform

from tipdrake.control.safety_rules import SafetyConfig
from tipdrake.eta import DEFAULT_ETA
from tipdrake.hardware.egm_session import EgmSessionConfig
from tipdrake.hardware.netft_driver import NetFtConfig
from tipdrake.hardware.station import HardwareStationConfig
from tipdrake.hardware.udp_tilt import UdpTiltConfig
from tipdrake.objects import TAG_ID, TAG_SIZE


@dataclass
class CameraTiltConfig:
    """A camera on this PC: CameraSource (OpenCV) + TagTilt. X_WC is required: the pivot
    axis must be expressed in the camera frame, and only the rig's calibration knows it."""

    source: str = "0"  # device index (digits), stream URL or video file
    calibration: str = ""  # camera yaml (tipdrake calibrate-camera)
    X_WC: Transform | None = None
    rate_hz: float = 30.0
    tag_id: int = TAG_ID
    tag_size: float = TAG_SIZE  # m, the black square's edge


@dataclass
class KnownTruth:
    """Reference values measured some other way (a scale, a balance test), for rel_error."""

    mass: float = 0.0  # kg
    z_c: float = 0.0  # m above the pivot line


@dataclass
class HardwareConfig(HardwareStationConfig):
    """The real rig (a HardwareStationConfig, plus what the run around the station needs).

    The object's pivot line and planar CoM come from the scenario's scene (the method
    assumes the planar CoM is known); its SDF mass is NOT taken as truth on the rig: `truth`
    states one when it was measured some other way.
    """

    tilt: UdpTiltConfig | CameraTiltConfig = field(default_factory=UdpTiltConfig)
    eta: float = DEFAULT_ETA
    controller: str = "mpc"  # or "constant"
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    q0_tolerance: float = math.radians(1.0)  # rad, per joint, measured vs the scenario's q0
    ft_stale_s: float = 0.1  # s: a stale Net F/T stream this long stops the run
    max_trial_s: float = 120.0  # s of diagram time
    truth: KnownTruth | None = None
    # kg, the mass the F/T reads beyond its measuring point (tool, adapter, ball); None: the
    # tool model's (models/irb120/tool.sdf). The estimator removes its inertial force.
    tool_mass: float | None = None
    # Diagram seconds per wall second. 1 on the real arm (anything else is refused unless
    # EGM is on loopback): a busy test machine runs `egm-sim --time-scale 0.5` and this 0.5.
    time_scale: float = 1.0


@dataclass
class EgmDriver:
    """The arm's driver (scenario `model_drivers: {irb120: !EgmDriver ...}`): joint
    positions streamed over ABB EGM, sampled and commanded every period_s. The Drake
    hardware_sim spelling of `hardware.egm`, `hardware.egm_period_s` and
    `hardware.stop_on_egm_fault`, which LoadScenario fills from it."""

    session: EgmSessionConfig = field(default_factory=EgmSessionConfig)
    period_s: float = 0.004
    stop_on_fault: bool = True

    def apply_to(self, hardware: HardwareStationConfig) -> None:
        hardware.egm = self.session
        hardware.egm_period_s = self.period_s
        hardware.stop_on_egm_fault = self.stop_on_fault


@dataclass
class NetFtSensorDriver:
    """The tool's F/T sensor driver (`model_drivers: {tool: !NetFtSensorDriver ...}`): an
    ATI Net F/T streaming RDT records, sampled every period_s. The hardware_sim spelling of
    `hardware.netft` and `hardware.ft_period_s`."""

    sensor: NetFtConfig = field(default_factory=NetFtConfig)
    period_s: float = 0.002

    def apply_to(self, hardware: HardwareStationConfig) -> None:
        hardware.netft = self.sensor
        hardware.ft_period_s = self.period_s
