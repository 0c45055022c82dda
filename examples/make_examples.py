"""Regenerate the example trial logs in this folder from tipdrake's synthetic generator.

    python examples/make_examples.py

box: the paper's reference box (objects.md truth) at eta = 0.1, with the DESIGN.md noise
model (force bias and drift, a 30 Hz tag with noise, latency, drops and sign flips), logged
with quaternions so the example also exercises the orientation columns.
"""

from pathlib import Path

from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial
from tipdrake.trial import write_trial

HERE = Path(__file__).parent


def main() -> None:
    box = SyntheticObject(name="box")  # defaults are the paper's box
    trial = make_trial(box, SyntheticConfig(eta=0.1, log_quaternion=True), seed=7)
    for path in write_trial(trial, HERE / "box"):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
