"""Fault injection for tests and dry runs: a pass-through that freezes its signal.

A frozen F/T stream (a stuck driver, a dead cable behind a buffering box) repeats the last
reading bit for bit; the safety monitor must notice. Inserted by TrialConfig.freeze_wrench_at.
"""

from __future__ import annotations

from pydrake.systems.framework import BasicVector, LeafSystem


class FreezeAfter(LeafSystem):
    """Output = input until t_freeze, then the input's value at t_freeze forever."""

    def __init__(self, size: int, t_freeze: float, period_s: float):
        super().__init__()
        self._t_freeze = t_freeze
        self._u = self.DeclareVectorInputPort("u", size)
        self._held = self.DeclareDiscreteState(size)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("y", size, self._calc, {self.xd_ticket(), self.time_ticket()})

    def _update(self, context, discrete_state) -> None:
        if context.get_time() <= self._t_freeze:
            discrete_state.get_mutable_vector(self._held).SetFromVector(self._u.Eval(context))

    def _calc(self, context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._held).get_value())
