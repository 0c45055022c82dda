"""What the emulated robot does with the reference it receives: the `JointModel` interface.

The EGM emulator only needs "given the reference, where are the joints after dt". The default
is ABB's documented joint-mode law (egm.md: speed = k (pos_ref - pos) + speed_ref), limited to
the IRB120 joint speeds; a Drake-plant-driven model can implement the same two methods and be
passed to EgmRobotEmulator instead. Pure numpy.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tipdrake.hardware.irb120_limits import (
    JOINT_LOWER_RAD,
    JOINT_MAX_SPEED_RAD_S,
    JOINT_UPPER_RAD,
)


class JointModel(Protocol):
    """Robot joints driven by a reference; rad, rad/s, s."""

    def position(self) -> np.ndarray:
        """Current joint positions (what the robot reports as feedback)."""
        ...

    def step(self, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> np.ndarray:
        """Advance by `dt` tracking (q_ref, qd_ref); return the new positions."""
        ...


class FirstOrderJointModel:
    """speed = clip(k (q_ref - q) + qd_ref, +-max speed), integrated with explicit Euler and
    kept inside the joint limits: the robot's own loop as egm.md describes it."""

    def __init__(
        self,
        q0: np.ndarray,
        gain_per_s: float = 5.0,
        max_speed: np.ndarray = JOINT_MAX_SPEED_RAD_S,
    ):
        self._q = np.array(q0, dtype=float)
        self.gain_per_s = gain_per_s
        self.max_speed = np.asarray(max_speed, dtype=float)

    def position(self) -> np.ndarray:
        return self._q.copy()

    def step(self, q_ref: np.ndarray, qd_ref: np.ndarray, dt: float) -> np.ndarray:
        qd = self.gain_per_s * (q_ref - self._q) + qd_ref
        qd = np.clip(qd, -self.max_speed, self.max_speed)
        self._q = np.clip(self._q + qd * dt, JOINT_LOWER_RAD, JOINT_UPPER_RAD)
        return self._q.copy()
