"""Simulated wrist force/torque sensor: the flange weld's reaction wrench, as a real F/T reads it.

A real sensor reports the wrench the TOOL applies on it, in its own frame, sampled at its
rate, with bias, drift and noise, and it is tared by the user before contact. Drake's
reaction wrench at the weld is the opposite (the parent side acting on the child, at the
joint's child frame), so it is negated. Everything distal to the weld (tool weight and
inertia) is in the reading, like on the real rig: tare it.

The tare and noise arithmetic are pure functions; the LeafSystem only samples and stores.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from tipdrake.noise import WrenchNoise, WrenchNoiseConfig


def sensor_wrench_from_reaction(F_CJc_Jc: SpatialForce) -> np.ndarray:
    """Torque-then-force (6,) the tool applies on the sensor, in the sensor frame Jc."""
    return -np.concatenate([F_CJc_Jc.rotational(), F_CJc_Jc.translational()])


def update_tare(offset: np.ndarray, count: int, raw: np.ndarray) -> tuple[np.ndarray, int]:
    """Running mean of the raw readings taken while taring: (new offset, new count)."""
    count += 1
    return offset + (raw - offset) / count, count


class FtSensor(LeafSystem):
    """Samples the reaction wrench of one weld joint at rate_hz, with tare and noise.

    Inputs: `reaction_forces` (the plant's list of SpatialForce by JointIndex), `tare` (1):
    while > 0.5 the raw reading is averaged into the offset (restarting at each rising edge);
    once it drops the offset is frozen. Outputs: `wrench` (6, torque then force, sensor
    frame) = raw - offset + noise(t), `wrench_true` (6) = raw (no tare, no noise). Both
    are held between samples; they read zero before the first sample.
    """

    def __init__(self, joint_index: int, rate_hz: float, noise: WrenchNoiseConfig, seed: int):
        super().__init__()
        self._joint_index = int(joint_index)
        self._noise = WrenchNoise(noise, np.random.default_rng(seed))
        self._reactions = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()])
        )
        self._tare = self.DeclareVectorInputPort("tare", 1)
        # State: [wrench (6), raw (6), offset (6), tare count (1)].
        self._state = self.DeclareDiscreteState(19)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._sample)
        self.DeclareVectorOutputPort("wrench", 6, self._output_slice(0))
        self.DeclareVectorOutputPort("wrench_true", 6, self._output_slice(6))

    def _output_slice(self, start: int):
        def calc(context, output: BasicVector) -> None:
            output.SetFromVector(context.get_discrete_state(self._state).value()[start : start + 6])

        return calc

    def _sample(self, context, discrete_state) -> None:
        x = context.get_discrete_state(self._state).value()
        offset, count = x[12:18], int(x[18])
        reactions = self._reactions.Eval(context)
        raw = sensor_wrench_from_reaction(reactions[self._joint_index])
        taring = self._tare.HasValue(context) and self._tare.Eval(context)[0] > 0.5
        if taring:
            offset, count = update_tare(offset, count, raw)
        else:
            count = 0  # the next tare starts a fresh average
        wrench = raw - offset + self._noise.sample(context.get_time())
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([wrench, raw, offset, [count]])
        )
