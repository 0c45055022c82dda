"""FingertipKinematics: where the fingertip is and how the F/T sensor is turned, from the
MEASURED joints (forward kinematics of an arm-only plant), so no controller or estimator
needs the simulator's cheat ports -- the same system runs against the real arm."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import BasicVector, LeafSystem


class FingertipKinematics(LeafSystem):
    """in `irb120.position_measured` (6); out `fingertip.position` (3, W) and
    `sensor.rotation` (9, R_WS row-major)."""

    def __init__(self, plant: MultibodyPlant, fingertip: Frame, sensor: Frame):
        super().__init__()
        self._plant = plant
        self._fingertip = fingertip
        self._sensor = sensor
        self._plant_context = plant.CreateDefaultContext()
        # Both outputs come from one forward-kinematics pass per measured q: a memo of the
        # last q (a pure function of it, like the scratch context above) instead of a
        # Drake cache entry, whose Python calc would cost more than the FK it saves.
        self._memo_q: bytes | None = None
        self._p_WF = np.zeros(3)
        self._R_WS = np.eye(3).reshape(9)
        self._q = self.DeclareVectorInputPort("irb120.position_measured", 6)
        self.DeclareVectorOutputPort("fingertip.position", 3, self._calc_position)
        self.DeclareVectorOutputPort("sensor.rotation", 9, self._calc_rotation)

    def _forward_kinematics(self, context) -> None:
        q = self._q.Eval(context)
        key = q.tobytes()
        if key == self._memo_q:
            return
        self._plant.SetPositions(self._plant_context, q)
        self._p_WF = self._fingertip.CalcPoseInWorld(self._plant_context).translation()
        R_WS = self._sensor.CalcPoseInWorld(self._plant_context).rotation().matrix()
        self._R_WS = np.asarray(R_WS).reshape(9)
        self._memo_q = key

    def _calc_position(self, context, output: BasicVector) -> None:
        self._forward_kinematics(context)
        output.SetFromVector(self._p_WF)

    def _calc_rotation(self, context, output: BasicVector) -> None:
        self._forward_kinematics(context)
        output.SetFromVector(self._R_WS)
