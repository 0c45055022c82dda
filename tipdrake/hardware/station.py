"""The hardware station: the real IRB120 (EGM) and Net F/T behind the simulated station's ports.

`MakeHardwareStation(config)` (what `tipdrake.station.MakeStation(scenario, hardware=True)`
builds from scenario.hardware) returns a Diagram exporting exactly the sim station's names,
less its cheat ports: input `irb120.position`, `ft_sensor.tare`; outputs
`irb120.position_measured`, `irb120.velocity_estimated`, `ft_sensor.wrench`,
`irb120.egm_fault` and `ft_sensor.stale` for a safety monitor. The camera
(`camera0.rgb_image`) is added by whoever owns the camera source. Building the diagram
opens the EGM port and starts answering the robot (holding it where its first message found
it until a target arrives); Simulator initialization then waits for the robot's first
message and starts the Net F/T stream. Call ShutdownHardwareStation when done so the arm is
brought to rest, the port released and the sensor stream stopped.
"""

from dataclasses import dataclass, field

from pydrake.systems.framework import Diagram, DiagramBuilder

from tipdrake.hardware.egm_robot_interface import EgmRobotInterface
from tipdrake.hardware.egm_session import EgmSession, EgmSessionConfig
from tipdrake.hardware.netft_driver import NetFtConfig, NetFtDriver
from tipdrake.hardware.netft_sensor import NetFtSensor

EGM_SYSTEM_NAME = "egm_robot_interface"
NETFT_SYSTEM_NAME = "netft_sensor"


@dataclass
class HardwareStationConfig:
    """Loadable with pydrake.common.yaml.yaml_load_typed (nested dataclasses)."""

    egm: EgmSessionConfig = field(default_factory=EgmSessionConfig)
    netft: NetFtConfig = field(default_factory=NetFtConfig)
    egm_period_s: float = 0.004  # the robot's cycle; the diagram samples/commands at it
    ft_period_s: float = 0.002  # sample the F/T stream at 500 Hz
    stop_on_egm_fault: bool = True  # end the simulation on any EGM fault


def MakeHardwareStation(config: HardwareStationConfig) -> Diagram:
    session = EgmSession(config.egm)
    try:
        session.start()
        driver = NetFtDriver(config.netft)
    except Exception:
        session.close()
        raise
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem(
        EGM_SYSTEM_NAME,
        EgmRobotInterface(session, config.egm_period_s, config.stop_on_egm_fault),
    )
    sensor = builder.AddNamedSystem(NETFT_SYSTEM_NAME, NetFtSensor(driver, config.ft_period_s))
    builder.ExportInput(robot.get_input_port(), "irb120.position")
    builder.ExportInput(sensor.get_input_port(), "ft_sensor.tare")
    for system in (robot, sensor):
        for i in range(system.num_output_ports()):
            port = system.get_output_port(i)
            builder.ExportOutput(port, port.get_name())
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return diagram


def ShutdownHardwareStation(diagram: Diagram) -> None:
    """Brake the EGM command to rest, stop the Net F/T stream and close the EGM port (the
    robot then times out and RAPID runs EGMStop). Safe to call twice.

    The brake comes first because a run can end mid-motion (a watchdog, an error, an EGM
    fault): the robot keeps the last reply it got, so closing at once would stop its
    reference dead instead of ramping it down."""
    sensor = diagram.GetSubsystemByName(NETFT_SYSTEM_NAME)
    robot = diagram.GetSubsystemByName(EGM_SYSTEM_NAME)
    robot.session.bring_to_rest()
    sensor.driver.stop()
    robot.session.close()
