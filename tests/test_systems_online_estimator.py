"""OnlineTipEstimator in a diagram: each logged row pairs readings of one instant."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    MatrixGain,
    TrajectorySource,
    ZeroOrderHold,
)
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.control.push_logic import Phase
from tipdrake.estimation.online import OnlineConfig
from tipdrake.synthetic import SyntheticObject, make_trial
from tipdrake.systems.online_estimator import OnlineTipEstimator

RATE_HZ = 500.0


def _log(wrench_lag_ticks: int):
    """A wrench sampled by a zero-order hold that ticks with the estimator (like the
    simulated F/T) and a fingertip position read as it is; both ramp with time."""
    meta = make_trial(SyntheticObject(), seed=0).meta
    builder = DiagramBuilder()
    ramp = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.0]] * 9))
    source = builder.AddSystem(TrajectorySource(ramp))  # 9 rows, each = t
    hold = builder.AddSystem(ZeroOrderHold(1.0 / RATE_HZ, 6))
    est = builder.AddSystem(
        OnlineTipEstimator(
            meta.geometry(), meta, OnlineConfig(), RATE_HZ, wrench_lag_ticks=wrench_lag_ticks
        )
    )
    split_w = builder.AddSystem(MatrixGain(np.eye(9)[:6]))  # rows 0-5: the wrench
    split_p = builder.AddSystem(MatrixGain(np.eye(9)[6:]))  # rows 6-8: the position
    builder.Connect(source.get_output_port(), split_w.get_input_port())
    builder.Connect(source.get_output_port(), split_p.get_input_port())
    builder.Connect(split_w.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), est.GetInputPort("ft_sensor.wrench"))
    builder.Connect(split_p.get_output_port(), est.GetInputPort("fingertip.position"))
    for name, value in (
        ("sensor.rotation", np.eye(3).ravel()),
        ("theta", [0.0]),
        ("tag_visible", [1.0]),
        ("tilt_age", [0.0]),
        ("phase", [float(Phase.PUSH)]),
    ):
        const = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(const.get_output_port(), est.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.05)
    return est.estimator(est.GetMyContextFromRoot(simulator.get_context())).trial()


def test_held_back_kinematics_meet_the_wrench_sampled_with_them():
    trial = _log(wrench_lag_ticks=1)
    # The finger's force on the object is minus the sensor's (DESIGN.md); every channel = t.
    np.testing.assert_allclose(-trial.force[:, 0], trial.t, atol=1e-9)
    np.testing.assert_allclose(trial.p[:, 0], trial.t, atol=1e-9)


def test_without_holding_back_the_wrench_trails_by_one_sample():
    trial = _log(wrench_lag_ticks=0)
    np.testing.assert_allclose(trial.p[:, 0], trial.t, atol=1e-9)
    lag = trial.t[1:] + trial.force[1:, 0]
    assert lag == pytest.approx(np.full(len(lag), 1.0 / RATE_HZ), abs=1e-9)


def test_a_negative_lag_is_refused():
    meta = make_trial(SyntheticObject(), seed=0).meta
    with pytest.raises(ValueError, match="wrench_lag_ticks"):
        OnlineTipEstimator(meta.geometry(), meta, OnlineConfig(), wrench_lag_ticks=-1)
