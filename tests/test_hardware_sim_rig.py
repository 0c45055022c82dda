"""SimulatedRig: the Drake station as the "robot" of a loopback dry run.

The rig alone (a JointModel that tracks and holds, a sensor reading with the scenario's noise,
a clean close), then the whole real-arm path on 127.0.0.1: EGM emulator + Net F/T emulator
driven by the rig, the hardware station in a real-time Simulator commanding a small joint
move and a short scripted push into the box.
"""

import threading

import numpy as np
import pytest
from pydrake.math import RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.cli import main
from tipdrake.hardware.egm_emulator import EgmEmulatorConfig, EgmRobotEmulator
from tipdrake.hardware.egm_session import EgmFault, EgmSession, EgmSessionConfig
from tipdrake.hardware.netft_emulator import NetFtEmulator, NetFtEmulatorConfig
from tipdrake.hardware.sim_rig import SimulatedRig
from tipdrake.hardware.station import (
    HardwareStationConfig,
    MakeHardwareStation,
    ShutdownHardwareStation,
)
from tipdrake.noise import WrenchNoiseConfig
from tipdrake.objects import models_dir
from tipdrake.station import LoadScenario, PlanScriptedPush

CYCLE_S = 0.004
TOOL_WEIGHT_N = 0.321 * 9.80665  # ft_sensor + finger links (tool.sdf), as the station reports


def _box_scenario(noise: bool):
    scenario = LoadScenario(str(models_dir() / "scenarios" / "box.yaml"))
    if not noise:
        scenario.ft_sensor.noise = WrenchNoiseConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return scenario


def test_rig_tracks_and_holds_a_reference_and_reads_the_sensor_with_noise():
    with SimulatedRig(_box_scenario(noise=True)) as rig:
        q0 = np.asarray(rig.scenario.q0)
        np.testing.assert_allclose(rig.position(), q0, atol=1e-3)
        start = rig.latest()
        assert np.linalg.norm(start.wrench_true[3:]) == pytest.approx(TOOL_WEIGHT_N, abs=0.01)
        target = q0 + np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
        noise = []
        steps = 150
        for k in range(1, steps + 1):
            q_ref = q0 + min(1.0, k / 50) * (target - q0)  # 0.2 s ramp, then 0.4 s hold
            q = rig.step(q_ref, np.zeros(6), CYCLE_S)
            reading = rig.latest()
            noise.append(reading.wrench - reading.wrench_true)
        np.testing.assert_allclose(q, target, atol=2e-4)
        np.testing.assert_array_equal(rig.position(), q)
        assert reading.sim_time == pytest.approx(start.sim_time + steps * CYCLE_S, abs=1e-9)
        # a turn about the base's vertical axis leaves the tool weight unchanged in S
        np.testing.assert_allclose(reading.wrench_true, start.wrench_true, atol=1e-3)
        # the box stays put: the finger starts 10 mm behind its face and moves sideways
        assert np.linalg.norm(rig.object_pose().translation() - start.X_WO.translation()) < 1e-5
        force_sd = np.std(np.array(noise)[:, 3:], axis=0)
        assert np.all((force_sd > 0.02) & (force_sd < 0.04))  # scenario default: 0.03 N
        timing = rig.timing()
        assert timing.steps == steps and timing.sim_time_advanced == pytest.approx(steps * CYCLE_S)
        assert 0.0 < timing.mean_step <= timing.max_step
        with pytest.raises(ValueError, match="non-finite"):
            rig.step(np.full(6, np.nan), np.zeros(6), CYCLE_S)
    with pytest.raises(RuntimeError, match="closed"):
        rig.step(target, np.zeros(6), CYCLE_S)
    np.testing.assert_array_equal(rig.position(), q)  # the last reading outlives close()


def _command_trajectory(q0: np.ndarray, push) -> tuple[PiecewisePolynomial, float, np.ndarray]:
    """Hold q0 (tare), turn joint 1 by 0.01 rad and back, then the scripted push.

    Returns (q(t), time the push trajectory starts, the turned configuration)."""
    q_turned = q0 + np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    breaks = [0.0, 0.4, 0.7, 1.3, 1.6]  # holds long enough for a robot lagging a busy machine
    q = PiecewisePolynomial.FirstOrderHold(
        breaks, np.column_stack([q0, q0, q_turned, q_turned, q0])
    )
    q_push = push.q_traj
    q_push.shiftRight(breaks[-1])
    q.ConcatenateInTime(q_push)
    return q, breaks[-1], q_turned


def test_rig_steps_on_the_plant_grid_so_a_smooth_move_reads_a_smooth_wrench():
    """Off-grid AdvanceTo targets (t0 + dt summed over thousands of steps) made the station
    skip or repeat a reference sample where the rounding flipped: wrist F/T jumps of up to
    0.38 N in this move (and false contacts on loopback). On the grid it stays smooth."""
    with SimulatedRig(_box_scenario(noise=False), reference_filter_s=0.02) as rig:
        q0 = np.asarray(rig.scenario.q0)
        away = np.array([0.0, -2e-3, 4e-3, 0.0, -2e-3, 0.0])  # rad/s: finger back, off the box
        start = rig.latest().sim_time
        forces, times = [], []
        for k in range(1, 1251):  # 2.5 s in 2 ms robot cycles (half-speed loopback)
            s = k * 0.002
            rig.step(q0 + away * (s * s / 2 if s < 1.0 else s - 0.5), np.zeros(6), 0.002)
            forces.append(rig.latest().wrench_true[3:])
            times.append(rig.latest().sim_time)
        steps = np.linalg.norm(np.diff(forces, axis=0), axis=1)
        assert steps.max() < 0.01, f"{steps.max():.3f} N at t = {times[int(steps.argmax())]}"
        grid = rig.scenario.plant.time_step
        assert times[-1] == round(start / grid + 2500) * grid  # exactly, not within a tolerance


def test_dry_run_egm_and_netft_on_loopback_follow_the_rig_and_see_the_push():
    rig = SimulatedRig(_box_scenario(noise=False))
    netft = robot = station = None
    try:
        q0 = np.asarray(rig.scenario.q0)
        push = PlanScriptedPush(rig.scenario, speed=0.02, theta_target=np.radians(2.0))
        q_command, t_push, q_turned = _command_trajectory(q0, push)
        netft = NetFtEmulator(NetFtEmulatorConfig(port=0), wrench_source=rig.wrench_source)
        netft.start()
        config = HardwareStationConfig(egm=EgmSessionConfig(port=0, comm_timeout_s=0.5))
        config.netft.port = netft.local_address[1]
        station = MakeHardwareStation(config)
        session = station.GetSubsystemByName("egm_robot_interface").session
        robot = EgmRobotEmulator(EgmEmulatorConfig(port=session.local_address[1]), model=rig)
        robot.start()

        builder = DiagramBuilder()
        hw = builder.AddSystem(station)
        command = builder.AddSystem(TrajectorySource(q_command))
        builder.Connect(command.get_output_port(), hw.GetInputPort("irb120.position"))
        tare_window = PiecewisePolynomial.ZeroOrderHold([0.0, 0.1, 0.35, 100.0], [[0, 1, 0, 0]])
        tare = builder.AddSystem(TrajectorySource(tare_window))
        builder.Connect(tare.get_output_port(), hw.GetInputPort("ft_sensor.tare"))
        simulator = Simulator(builder.Build())
        simulator.set_target_realtime_rate(1.0)
        simulator.Initialize()  # waits for the robot's first message, starts the F/T stream
        rig_start = rig.latest().sim_time
        context = hw.GetMyContextFromRoot(simulator.get_context())

        def measured(name: str) -> np.ndarray:
            return hw.GetOutputPort(name).Eval(context).copy()

        simulator.AdvanceTo(0.3)
        raw_at_rest = rig.latest().wrench  # what the tare window averages (noise off: constant)
        turn = []  # (station's measured joint 1, the rig's own) during the ramp
        for t in np.linspace(0.45, 0.65, 5):
            simulator.AdvanceTo(t)
            turn.append((measured("irb120.position_measured")[0], rig.position()[0]))
        seen_q1, rig_q1 = np.array(turn).T
        assert np.all(np.diff(seen_q1) >= 0) and seen_q1[-1] > seen_q1[0]
        assert np.all((seen_q1 > q0[0] - 1e-4) & (seen_q1 < q_turned[0]))
        assert np.all(seen_q1 <= rig_q1 + 2e-5)  # the station sees the rig's past, never ahead
        simulator.AdvanceTo(1.3)  # at rest, turned
        np.testing.assert_allclose(measured("irb120.position_measured"), q_turned, atol=2e-4)
        at_rest = measured("ft_sensor.wrench")  # tared: the tool's weight is gone
        np.testing.assert_allclose(at_rest[:3], 0.0, atol=1e-3)  # N m
        np.testing.assert_allclose(at_rest[3:], 0.0, atol=0.01)  # N (a real sensor: ~0.03 SD)

        t_final = t_push + push.t_end + 0.5  # the push, then 0.5 s holding still
        simulator.AdvanceTo(t_final)
        # A rig starved of CPU runs slower than real time, so the robot lags the station: let
        # it live until t_final on its own clock too (the command holds its last value).
        while (
            rig.latest().sim_time - rig_start < t_final
            and simulator.get_context().get_time() < t_final + 10.0
        ):
            simulator.AdvanceTo(simulator.get_context().get_time() + 0.05)
        seen = measured("ft_sensor.wrench")
        expected = rig.latest().wrench - raw_at_rest
        assert seen[5] < -0.3  # the box pushes the finger back along the tool axis (S z)
        np.testing.assert_allclose(seen, expected, atol=0.01)
        np.testing.assert_allclose(measured("irb120.position_measured"), rig.position(), atol=1e-5)
        tilt = RollPitchYaw(rig.object_pose().rotation()).pitch_angle()
        assert np.radians(1.0) < tilt < np.radians(2.5)
        assert measured("irb120.egm_fault")[0] == 0 and measured("ft_sensor.stale")[0] == 0
        assert session.status().fault == EgmFault.NONE
    finally:
        if robot is not None:
            robot.stop()
        if station is not None:
            ShutdownHardwareStation(station)
        if netft is not None:
            netft.stop()
        rig.close()


def test_egm_sim_with_the_drake_plant_streams_the_scenario_arm(capsys):
    assert main(["egm-sim", "--scenario", "models/scenarios/box.yaml"]) == 2
    assert "--plant drake" in capsys.readouterr().err
    assert main(["egm-sim", "--plant", "drake", "--scenario", "no/such.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err
    with EgmSession(EgmSessionConfig(port=0)) as session:
        args = ["egm-sim", "--plant", "drake", "--port", str(session.local_address[1])]
        args += ["--netft-port", "0", "--duration", "0.3", "--status-every", "0.1"]
        result = {}
        thread = threading.Thread(target=lambda: result.setdefault("rc", main(args)))
        thread.start()
        feedback = session.wait_for_first_message(10.0)
        thread.join(10.0)
        assert result["rc"] == 0
    q0 = LoadScenario(str(models_dir() / "scenarios" / "box.yaml")).q0
    np.testing.assert_allclose(feedback.q, q0, atol=1e-6)  # the scenario's arm, sag compensated
    out = capsys.readouterr().out
    assert "Drake station, object box" in out and "plant t=" in out and "Net F/T" in out
