"""Per-sample cost of the online estimator: the pure update (OnlineEstimator.add_sample)
and the LeafSystem's periodic update inside a Drake diagram (port evaluation included).

    python benchmarks/bench_online.py
"""

import dataclasses
import time

import numpy as np

from tipdrake.estimation.online import OnlineConfig, OnlineEstimator
from tipdrake.station import GetToolMass
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial


def main() -> None:
    trial = make_trial(SyntheticObject(name="box"), SyntheticConfig(eta=0.1), seed=0)
    # With the simulated tool's mass, as `tipdrake simulate` logs it: the update then also
    # removes the tool's inertial force.
    trial = dataclasses.replace(
        trial, meta=dataclasses.replace(trial.meta, tool_mass=GetToolMass())
    )
    geometry = trial.meta.geometry()
    fresh = trial.fresh
    theta = np.where(fresh, trial.theta, 0.0)
    best = []
    for _ in range(3):
        est = OnlineEstimator(geometry, OnlineConfig(eta=0.1), trial.meta)
        t0 = time.perf_counter()
        for i in range(len(trial)):
            est.add_sample(trial.t[i], trial.force[i], trial.p[i], theta[i], fresh[i])
        best.append((time.perf_counter() - t0) / len(trial) * 1e6)
    print(
        f"OnlineEstimator.add_sample: {min(best):.1f} us per sample "
        f"({len(trial)} samples, tool mass {trial.meta.tool_mass:.2f} kg; retract triggered"
        f" at t = {est.retract_time:.2f} s)"
    )
    t0 = time.perf_counter()
    fit = est.full_fit()
    print(
        f"full fit on the online log: {(time.perf_counter() - t0) * 1e3:.1f} ms, "
        f"status {fit.status}"
    )
    for lag in (0, 1):  # hardware, simulation (OnlineTipEstimator docstring)
        _bench_system(trial, lag)


def _bench_system(trial, wrench_lag_ticks: int) -> None:
    """The LeafSystem alone, fed by constant sources, stepped at 500 Hz."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from tipdrake.systems.online_estimator import OnlineTipEstimator

    builder = DiagramBuilder()
    est = builder.AddSystem(
        OnlineTipEstimator(
            trial.meta.geometry(),
            trial.meta,
            OnlineConfig(eta=0.1),
            wrench_lag_ticks=wrench_lag_ticks,
        )
    )
    values = {
        "ft_sensor.wrench": np.r_[0, 0, 0, 0, 0, -1.0],
        "fingertip.position": trial.p[0],
        "sensor.rotation": np.eye(3).reshape(9),
        "theta": [0.01],
        "tag_visible": [1.0],
        "phase": [2.0],
    }
    for name, value in values.items():
        src = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(src.get_output_port(), est.GetInputPort(name))
    sim = Simulator(builder.Build())
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(10.0)
    per = (time.perf_counter() - t0) / 5000 * 1e6
    print(
        f"OnlineTipEstimator periodic update in a diagram, wrench_lag_ticks={wrench_lag_ticks}: "
        f"{per:.1f} us per sample (includes the simulator's event dispatch and six port "
        "evaluations)"
    )


if __name__ == "__main__":
    main()
