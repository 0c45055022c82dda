"""TruthTilt's noiseless tilt agrees with the vision module's theta_about_axis."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import Context

from tipdrake.noise import TiltNoiseConfig
from tipdrake.systems.truth_tilt import TruthTilt
from tipdrake.vision.tilt import theta_about_axis


def _random_rotation(rng: np.random.Generator) -> RotationMatrix:
    q = rng.normal(size=4)
    return RotationMatrix(Quaternion(q / np.linalg.norm(q)))


def _set_pose(system: TruthTilt, context: Context, R_WO: RotationMatrix) -> None:
    system.GetInputPort("object.pose").FixValue(context, RigidTransform(R_WO, [0.1, 0.2, 0.0]))


def test_theta_true_matches_theta_about_axis_for_any_rest_and_pose():
    rng = np.random.default_rng(4)
    axis_W = np.array([0.3, -2.0, 0.0])  # not unit: TruthTilt normalises it
    system = TruthTilt(axis_W, TiltNoiseConfig(sd_deg=0.0, zero_offset_deg=0.0, drop_prob=0.0))
    for _ in range(20):
        context = system.CreateDefaultContext()
        R_rest = _random_rotation(rng)
        _set_pose(system, context, R_rest)
        system.ExecuteInitializationEvents(context)
        # A tilt about the axis plus a little rotation about another axis, as a real
        # object's yaw or wobble would add.
        tilt = AngleAxis(rng.uniform(-0.6, 0.6), axis_W / np.linalg.norm(axis_W))
        R_tilt = RotationMatrix(tilt).multiply(
            RotationMatrix.MakeXRotation(rng.uniform(-0.05, 0.05))
        )
        R_WO = R_tilt.multiply(R_rest)
        _set_pose(system, context, R_WO)
        expected = theta_about_axis(
            R_WO.ToQuaternion().wxyz()[None, :], axis_W, R_rest.ToQuaternion().wxyz()
        )[0]
        got = system.GetOutputPort("theta_true").Eval(context)[0]
        assert got == pytest.approx(expected, abs=1e-12)
