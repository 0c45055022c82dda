"""TruthTilt: the object's tilt from the simulator's pose, degraded like a tag tracker.

`tipdrake simulate --tilt truth` uses it instead of rendering and detecting the AprilTag:
frames at the camera rate, held between, with the DESIGN.md tag noise (white noise, a zero
offset, dropped frames), so the estimator sees what a camera would give it, cheaply. The
angle is the rotation about the pivot axis relative to the pose at t = 0 (the rest pose).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from tipdrake.noise import TiltNoiseConfig


class TruthTilt(LeafSystem):
    """in `object.pose` (abstract RigidTransform); out `theta`, `tag_visible`, `tilt_age`
    (same names as TagTilt) and `theta_true` (noiseless, for ground truth only)."""

    def __init__(self, axis_W: np.ndarray, noise: TiltNoiseConfig, seed: int = 0):
        super().__init__()
        self._axis = np.asarray(axis_W, dtype=float) / np.linalg.norm(axis_W)
        self._noise = noise
        self._rng = np.random.default_rng(seed)
        self._zero = math.radians(self._rng.uniform(-noise.zero_offset_deg, noise.zero_offset_deg))
        self._pose = self.DeclareAbstractInputPort(
            "object.pose", AbstractValue.Make(RigidTransform())
        )
        # state: [theta_meas, visible, last_good_time, rest quaternion (4)]
        self._state = self.DeclareDiscreteState([0.0, 0.0, -math.inf, 1.0, 0.0, 0.0, 0.0])
        self.DeclareInitializationDiscreteUpdateEvent(self._init)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / noise.rate_hz, 0.0, self._frame)
        self.DeclareVectorOutputPort("theta", 1, lambda c, o: o.SetAtIndex(0, self._x(c)[0]))
        self.DeclareVectorOutputPort("tag_visible", 1, lambda c, o: o.SetAtIndex(0, self._x(c)[1]))
        self.DeclareVectorOutputPort("tilt_age", 1, self._calc_age)
        self.DeclareVectorOutputPort("theta_true", 1, self._calc_true)

    def _x(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()

    def _quat(self, context) -> np.ndarray:
        return self._pose.Eval(context).rotation().ToQuaternion().wxyz()

    def _true(self, context, rest: np.ndarray) -> float:
        # One sample through Drake's AngleAxis: the same theta as
        # tipdrake.vision.tilt.theta_about_axis (a test checks it), without the array
        # checks that made it a tenth of a closed-loop trial's Python time.
        R_rel = (
            self._pose.Eval(context)
            .rotation()
            .multiply(RotationMatrix(Quaternion(rest / np.linalg.norm(rest))).inverse())
        )
        angle_axis = R_rel.ToAngleAxis()
        return angle_axis.angle() * float(angle_axis.axis() @ self._axis)

    def _init(self, context, discrete_state) -> None:
        x = np.array([self._zero, 1.0, context.get_time(), *self._quat(context)])
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _frame(self, context, discrete_state) -> None:
        x = self._x(context).copy()
        if self._rng.random() < self._noise.drop_prob:
            x[1] = 0.0  # dropped frame: hold the last reading, flag it
        else:
            sd = math.radians(self._noise.sd_deg)
            x[0] = self._true(context, x[3:7]) + self._zero + sd * self._rng.standard_normal()
            x[1], x[2] = 1.0, context.get_time()
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _calc_age(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_time() - self._x(context)[2])

    def _calc_true(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._true(context, self._x(context)[3:7]))
