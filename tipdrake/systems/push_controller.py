"""PushRetractController: the push-retract state machine (tipdrake.control.push_logic) as
a LeafSystem whose output is the desired fingertip pose for differential IK: the start
pose translated along the push, orientation locked, height constant."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from tipdrake.control.mpc_speed import ForceModel
from tipdrake.control.push_logic import PushConfig, PushLogic, PushState


class PushRetractController(LeafSystem):
    def __init__(
        self,
        X_WF_start: RigidTransform,
        push_direction_W: np.ndarray,
        config: PushConfig,
        dtheta_dx: float,
        period_s: float = 0.002,
    ):
        super().__init__()
        self._X_WF_start = X_WF_start
        self._u = np.asarray(push_direction_W, dtype=float)
        self._logic = PushLogic(config, dtheta_dx)
        self._period = period_s
        self._in = {
            name: self.DeclareVectorInputPort(name, size)
            for name, size in (
                ("retract", 1),
                ("abort", 1),
                ("contact", 1),
                ("force", 1),
                ("f_safe", 1),
                ("theta", 1),
                ("force_model", 4),
            )
        }
        self._state = self.DeclareAbstractState(AbstractValue.Make(PushState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._update)
        ticket = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort(
            "X_WE_desired",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc=ticket,
        )
        for name, fn in (
            ("ft_sensor.tare", lambda st, t: float(self._logic.tare_active(st, t))),
            ("phase", lambda st, t: float(st.phase)),
            ("push_speed", lambda st, t: st.v),
            ("done", lambda st, t: float(self._logic.done(st, t))),
        ):
            self.DeclareVectorOutputPort(name, 1, self._scalar(fn), prerequisites_of_calc=ticket)

    @property
    def logic(self) -> PushLogic:
        return self._logic

    def state(self, context) -> PushState:
        return context.get_abstract_state(self._state).get_value()

    def _update(self, context, state) -> None:
        st: PushState = state.get_mutable_abstract_state(self._state).get_mutable_value()
        v = {name: port.Eval(context) for name, port in self._in.items()}
        self._logic.step(
            st,
            context.get_time(),
            self._period,
            contact=v["contact"][0] > 0.5,
            retract=v["retract"][0] > 0.5,
            abort=v["abort"][0] > 0.5,
            theta=float(v["theta"][0]),
            model=ForceModel.from_vector(v["force_model"]),
            f_safe=float(v["f_safe"][0]),
        )

    def _calc_pose(self, context, output) -> None:
        st = self.state(context)
        X = RigidTransform(
            self._X_WF_start.rotation(), self._X_WF_start.translation() + st.s * self._u
        )
        output.set_value(X)

    def _scalar(self, fn):
        def calc(context, output: BasicVector) -> None:
            output.SetAtIndex(0, fn(self.state(context), context.get_time()))

        return calc
