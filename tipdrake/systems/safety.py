"""SafetyMonitor: watches the trial's signals and latches an abort on the first rule broken.

A thin Drake wrapper over tipdrake.control.safety_rules: every period_s it reads its inputs,
advances the pure rules, and keeps their immutable SafetyState in the Context's abstract
state, so cloned or reset contexts (Simulator restarts, Monte Carlo runs) start from their
own memory instead of sharing one.

Inputs (vector): `ft_sensor.wrench` (6, torque then force, sensor frame, tared), `theta` (1,
raw tilt, rad), `tilt_age` (1, s since the last fresh tilt sample; 0 for a truth source),
`fingertip.position` (3, ball centre in W), `theta_star` (1, predicted toppling angle, NaN
before a prediction), `phase` (1, PushRetractController's), `contact` (1, 0/1).
Outputs: `abort` (1, latched 0/1), `fault_code` (1, FaultCode value, 0 = none),
`fault_reason` (abstract str, "" while no fault). The outputs change only at updates.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem, State

from tipdrake.control.safety_rules import FaultCode, SafetyConfig, SafetyRules, SafetyState
from tipdrake.mechanics import PivotGeometry


class SafetyMonitor(LeafSystem):
    """Periodic safety watchdog of a push-retract trial (see the module docstring).

    push_direction: unit vector of the push in W; defaults to the pivot frame's push axis.
    """

    def __init__(
        self,
        config: SafetyConfig,
        geometry: PivotGeometry,
        period_s: float = 0.002,
        *,
        push_direction: np.ndarray | None = None,
    ):
        super().__init__()
        if not period_s > 0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        if push_direction is None:
            push_direction = geometry.push_direction
        self._rules = SafetyRules(config, geometry, push_direction)
        self._wrench = self.DeclareVectorInputPort("ft_sensor.wrench", 6)
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self._tilt_age = self.DeclareVectorInputPort("tilt_age", 1)
        self._fingertip = self.DeclareVectorInputPort("fingertip.position", 3)
        self._theta_star = self.DeclareVectorInputPort("theta_star", 1)
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._contact = self.DeclareVectorInputPort("contact", 1)
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(SafetyState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_s, 0.0, self._on_sample)
        state_ticket = {self.abstract_state_ticket(self._state_index)}
        self.DeclareVectorOutputPort("abort", BasicVector(1), self._calc_abort, state_ticket)
        self.DeclareVectorOutputPort(
            "fault_code", BasicVector(1), self._calc_fault_code, state_ticket
        )
        self.DeclareAbstractOutputPort(
            "fault_reason", lambda: AbstractValue.Make(""), self._calc_reason, state_ticket
        )

    @property
    def rules(self) -> SafetyRules:
        return self._rules

    def safety_state(self, context: Context) -> SafetyState:
        """The rules' memory in this system's context (fault, reason, t_fault, ...)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _on_sample(self, context: Context, state: State) -> None:
        old = self.safety_state(context)
        if old.fault != FaultCode.NONE:
            return  # latched: skip reading the inputs
        new = self._rules.step(
            old,
            context.get_time(),
            self._wrench.Eval(context),
            self._theta.Eval(context)[0],
            self._tilt_age.Eval(context)[0],
            self._fingertip.Eval(context),
            self._theta_star.Eval(context)[0],
            self._phase.Eval(context)[0],
            self._contact.Eval(context)[0],
        )
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _calc_abort(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self.safety_state(context).fault != FaultCode.NONE))

    def _calc_fault_code(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(int(self.safety_state(context).fault)))

    def _calc_reason(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self.safety_state(context).reason)
