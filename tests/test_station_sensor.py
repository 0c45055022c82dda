"""The arm holds commanded joints; the simulated F/T reads the tool weight, and tares to zero."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.noise import WrenchNoiseConfig
from tipdrake.station import MakeArmPlant, MakeStation, ResolveScenario, Scenario

G = 9.81
TOOL_MASS = 0.255 + 0.066


def _run(scenario, q_cmd, tare_window, t_end):
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario))
    q_src = builder.AddSystem(ConstantVectorSource(q_cmd))
    builder.Connect(q_src.get_output_port(), station.GetInputPort("irb120.position"))
    t0, t1 = tare_window
    tare = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold([0, t0, t1, t_end + 1], [[0, 1, 0, 0]]))
    )
    builder.Connect(tare.get_output_port(), station.GetInputPort("ft_sensor.tare"))
    logs = {
        name: LogVectorOutput(station.GetOutputPort(name), builder, 2e-3)
        for name in ("ft_sensor.wrench", "ft_sensor.wrench_true", "irb120.position_measured")
    }
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(t_end)
    context = simulator.get_context()
    return {
        k: (v.FindLog(context).sample_times(), v.FindLog(context).data().T) for k, v in logs.items()
    }


@pytest.fixture(scope="module")
def hold_run():
    scenario = ResolveScenario(Scenario())
    q_cmd = np.array(scenario.q0) + [0.15, -0.1, 0.1, 0.2, 0.1, -0.3]
    return scenario, q_cmd, _run(scenario, q_cmd, (1.2, 1.5), 2.0)


def test_arm_holds_commanded_configuration_within_1mm(hold_run):
    scenario, q_cmd, logs = hold_run
    plant, fingertip = MakeArmPlant(scenario)
    context = plant.CreateDefaultContext()
    t, q = logs["irb120.position_measured"]
    plant.SetPositions(context, q_cmd)
    p_cmd = fingertip.CalcPoseInWorld(context).translation()
    for q_meas in q[t > 1.0]:
        plant.SetPositions(context, q_meas)
        assert np.linalg.norm(fingertip.CalcPoseInWorld(context).translation() - p_cmd) < 1e-3


def test_untared_reading_is_the_tool_weight(hold_run):
    scenario, q_cmd, logs = hold_run
    plant, _ = MakeArmPlant(scenario)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_cmd)
    sensor = plant.GetFrameByName("ft_sensor")
    R_SW = sensor.CalcPoseInWorld(context).rotation().inverse()
    f_expected = R_SW.multiply([0, 0, -TOOL_MASS * G])
    # Tool CoM in S: the sensor body's and the finger's, mass weighted.
    p_SCm = (0.255 * np.array([0, 0, 0.063]) + 0.066 * np.array([0, 0, 0.14])) / TOOL_MASS
    t, w_true = logs["ft_sensor.wrench_true"]
    at_rest = w_true[(t > 0.8) & (t < 1.2)]
    np.testing.assert_allclose(at_rest[:, 3:], np.tile(f_expected, (len(at_rest), 1)), atol=2e-3)
    np.testing.assert_allclose(at_rest[:, :3].mean(0), np.cross(p_SCm, f_expected), atol=1e-4)
    # Before the tare the noisy output is the same weight (plus the small noise).
    t, w = logs["ft_sensor.wrench"]
    before = w[(t > 0.8) & (t < 1.2)]
    np.testing.assert_allclose(before[:, 3:].mean(0), f_expected, atol=0.15)


def test_tared_reading_is_zero_within_noise(hold_run):
    scenario, _, logs = hold_run
    noise = scenario.ft_sensor.noise_config()
    t, w = logs["ft_sensor.wrench"]
    after = w[t > 1.55]
    # Residual bias + drift over 2 s + wander, then the white noise's 4-sigma mean band.
    bound = noise.bias + 2.0 * noise.drift + noise.drift_wander + 4 * noise.force_sd / 10
    assert np.all(np.abs(after[:, 3:].mean(0)) < bound)
    assert np.all(np.abs(after[:, :3].mean(0)) < noise.torque_bias + 4 * noise.torque_sd / 10)
    np.testing.assert_allclose(after[:, 3:].std(0), noise.force_sd, rtol=0.35)


def test_noiseless_tare_is_exact():
    scenario = ResolveScenario(Scenario())
    scenario.ft_sensor.noise = WrenchNoiseConfig(0, 0, 0, 0, 0, 0)
    logs = _run(scenario, np.array(scenario.q0), (0.3, 0.5), 0.7)
    t, w = logs["ft_sensor.wrench"]
    assert np.abs(w[t > 0.55]).max() < 1e-4
    # The sensor samples at 500 Hz: the output is held between samples.
    t_true, w_true = logs["ft_sensor.wrench_true"]
    assert np.linalg.norm(w_true[-1, 3:]) == pytest.approx(TOOL_MASS * G, rel=1e-3)
