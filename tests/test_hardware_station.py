"""The hardware station against both emulators on loopback: same port names as the sim,
YAML-loadable config, a commanded move, and a robot that goes silent ending the run."""

import threading

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from tipdrake.cli import main
from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmFaultInjection, EgmRobotEmulator
from tipdrake.hardware.egm_session import EgmFault, EgmSession, EgmSessionConfig
from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig
from tipdrake.hardware.station import (
    HardwareStationConfig,
    MakeHardwareStation,
    ShutdownHardwareStation,
)
from tipdrake.objects import models_dir
from tipdrake.station import CHEAT_PORTS, LoadScenario, MakeStation

Q0 = np.array([0.0, 0.2, -0.2, 0.0, 0.6, 0.0])


def test_config_loads_from_yaml():
    config = yaml_load_typed(
        schema=HardwareStationConfig,
        data="""
egm: {address: 0.0.0.0, port: 6511, max_step_rad: 0.002}
netft: {address: 192.0.2.10, calibration: {counts_per_torque: 1000.0,
                                          torque_unit_in_newton_metre: 0.001}}
stop_on_egm_fault: false
""",
    )
    assert (config.egm.address, config.egm.port, config.egm.max_step_rad) == (
        "0.0.0.0",
        6511,
        0.002,
    )
    assert config.netft.calibration.torque_unit_in_newton_metre == 0.001
    assert config.netft.port == 49152 and config.stop_on_egm_fault is False


def test_station_ports_motion_and_fault_termination():
    ft = NetFtEmulator(
        NetFtEmulatorConfig(port=0), wrench_source=lambda t: np.array([0, 0, 0, 0, 0, -3.0])
    )
    ft.start()
    config = HardwareStationConfig(
        egm=EgmSessionConfig(port=0, comm_timeout_s=0.2, max_step_rad=0.004),
    )
    config.netft.port = ft.local_address[1]
    station = MakeHardwareStation(config)
    session = station.GetSubsystemByName("egm_robot_interface").session
    robot = EgmRobotEmulator(
        EgmEmulatorConfig(
            port=session.local_address[1], q0=list(Q0),
            faults=EgmFaultInjection(stop_sending_after_s=0.6),
        )
    )  # fmt: skip
    robot.start()
    try:
        inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
        outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
        assert inputs == {"irb120.position", "ft_sensor.tare"}
        assert {"irb120.position_measured", "irb120.velocity_estimated", "ft_sensor.wrench"} <= (
            outputs
        )
        assert outputs - {
            "irb120.position_measured",
            "irb120.velocity_estimated",
            "ft_sensor.wrench",
        } == {"irb120.egm_fault", "ft_sensor.stale"}
        builder = DiagramBuilder()
        hw = builder.AddSystem(station)
        target = builder.AddSystem(ConstantVectorSource(Q0 + np.array([0.05, 0, 0, 0, 0, 0])))
        builder.Connect(target.get_output_port(), hw.GetInputPort("irb120.position"))
        tare = builder.AddSystem(ConstantVectorSource(np.array([0.0])))
        builder.Connect(tare.get_output_port(), hw.GetInputPort("ft_sensor.tare"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()
        simulator.AdvanceTo(0.4)
        context = hw.GetMyContextFromRoot(simulator.get_context())
        q = hw.GetOutputPort("irb120.position_measured").Eval(context)
        assert 0.0 < q[0] - Q0[0] <= 0.05 + 1e-9  # moving towards the target
        np.testing.assert_allclose(q[1:], Q0[1:], atol=1e-9)
        np.testing.assert_allclose(
            hw.GetOutputPort("ft_sensor.wrench").Eval(context), [0, 0, 0, 0, 0, -3.0], atol=1e-5
        )
        assert hw.GetOutputPort("irb120.egm_fault").Eval(context)[0] == 0
        status = simulator.AdvanceTo(5.0)  # the robot goes silent at 0.6 s: ends early
        assert status.reason() == status.reason().kReachedTerminationCondition
        assert simulator.get_context().get_time() < 2.0
        assert session.status().fault == EgmFault.COMM_TIMEOUT
    finally:
        robot.stop()
        ShutdownHardwareStation(station)
        ft.stop()


def test_egm_sim_command_streams_to_a_session_and_rejects_bad_flags(capsys):
    assert main(["egm-sim", "--loss", "1.5"]) == 2
    assert "probability" in capsys.readouterr().err
    with EgmSession(EgmSessionConfig(port=0)) as session:
        port = str(session.local_address[1])
        args = ["egm-sim", "--port", port, "--duration", "0.3", "--status-every", "0.1"]
        result = {}
        thread = threading.Thread(target=lambda: result.setdefault("rc", main(args)))
        thread.start()
        session.wait_for_first_message(2.0)
        thread.join(3.0)
        assert result["rc"] == 0
    assert "sent" in capsys.readouterr().out


def _port_names(diagram) -> tuple[set[str], set[str]]:
    inputs = {diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())}
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    return inputs, outputs


def test_make_station_with_hardware_exports_the_simulated_station_ports():
    """One MakeStation: with hardware=True the EGM + Net F/T station of scenario.hardware,
    whose ports are exactly the simulated station's less its cheat ports."""
    ft = NetFtEmulator(NetFtEmulatorConfig(port=0), wrench_source=lambda t: np.zeros(6))
    ft.start()
    scenario = LoadScenario(str(models_dir() / "scenarios" / "box.yaml"))
    scenario.camera.enabled = False
    scenario.hardware.egm.port = 0
    scenario.hardware.netft.port = ft.local_address[1]
    station = MakeStation(scenario, hardware=True)
    try:
        assert station.HasSubsystemNamed("egm_robot_interface")
        hw_inputs, hw_outputs = _port_names(station)
    finally:
        ShutdownHardwareStation(station)
        ft.stop()
    sim_inputs, sim_outputs = _port_names(MakeStation(scenario))
    assert hw_inputs == sim_inputs
    assert hw_outputs == sim_outputs - set(CHEAT_PORTS)
    assert set(CHEAT_PORTS) <= sim_outputs
