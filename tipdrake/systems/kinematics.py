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
        self._q = self.DeclareVectorInputPort("irb120.position_measured", 6)
        self.DeclareVectorOutputPort("fingertip.position", 3, self._calc_position)
        self.DeclareVectorOutputPort("sensor.rotation", 9, self._calc_rotation)

    def _update(self, context) -> None:
        self._plant.SetPositions(self._plant_context, self._q.Eval(context))

    def _calc_position(self, context, output: BasicVector) -> None:
        self._update(context)
        X_WF = self._fingertip.CalcPoseInWorld(self._plant_context)
        output.SetFromVector(X_WF.translation())

    def _calc_rotation(self, context, output: BasicVector) -> None:
        self._update(context)
        R_WS = self._sensor.CalcPoseInWorld(self._plant_context).rotation().matrix()
        output.SetFromVector(np.asarray(R_WS).reshape(9))
