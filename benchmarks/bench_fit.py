"""Median wall time of one full offline estimate (conditioning, segmentation, kinematic
tilt, push + retract + combined fits, confidence intervals) on a 10 s, 500 Hz trial: a
clean one, and a real rig's (its tag's latency not logged, so the estimate calibrates it).

    python benchmarks/bench_fit.py [--repeat 200] [--record]

Prints the machine's core count next to the figure: the paper reports 4.8-14.5 ms on an
i7-13700H. The estimate is single-threaded (BLAS threads pinned to 1 here). --record writes
the two medians into docs/performance.md's headline figures and the README's copy.
"""

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from tipdrake.estimation.estimate import estimate  # noqa: E402
from tipdrake.reproduce.readme import publish_headline  # noqa: E402
from tipdrake.synthetic import (  # noqa: E402
    SyntheticConfig,
    SyntheticObject,
    make_trial,
    real_rig_config,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--record", action="store_true", help="write the headline figure")
    args = parser.parse_args()
    # The paper's box, pushed at 12 mm/s to eta = 0.5: a 10 s log at 500 Hz.
    box, config = SyntheticObject(name="box"), SyntheticConfig(eta=0.5, speed=0.012)
    rig = real_rig_config(np.random.default_rng(0), base=config)
    medians = [
        _time(label, trial, args.repeat)
        for label, trial in (
            ("clean", make_trial(box, config, seed=0)),
            (
                f"real-rig tag, {1e3 * rig.tilt.latency_s:.0f} ms unlogged",
                make_trial(box, rig, seed=0),
            ),
        )
    ]
    if args.record:
        figure = f"{medians[0]:.1f} ms median (real-rig trial {medians[1]:.1f} ms), this machine"
        performance = publish_headline("one full estimate of a 10 s, 500 Hz trial", figure)
        print(f"recorded in {performance} and README.md")


def _time(label: str, trial, repeat: int) -> float:
    """Prints the timing and returns the median wall time, ms."""
    for _ in range(5):
        est = estimate(trial)
    assert est.ok, est.reason
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        estimate(trial)
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    wall, cpu = np.array(wall), np.array(cpu)
    print(
        f"{label}: full estimate of a {trial.t[-1] - trial.t[0]:.1f} s, {len(trial)}-sample "
        f"trial: median {np.median(wall):.2f} ms wall (p90 {np.quantile(wall, 0.9):.2f} ms), "
        f"{np.median(cpu):.2f} ms CPU ({repeat} runs, {os.cpu_count()} cores, one "
        f"thread; load average {os.getloadavg()[0]:.1f})"
    )
    return float(np.median(wall))


if __name__ == "__main__":
    main()
