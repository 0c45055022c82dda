"""EgmRobotInterface: the IRB120 over EGM as a Drake system with the simulated arm's ports.

Input `irb120.position` (6, rad) becomes the session's joint target at every period;
outputs `irb120.position_measured` (rad), `irb120.velocity_estimated` (rad/s) and
`irb120.egm_fault` (1: 0 = healthy, else EGM_FAULT_CODES index) are sampled from the
session into discrete state, so the diagram stays a normal discrete-time system. The session
does the safety work (step limits, timeouts, holds); this wrapper only moves numbers.
At initialization it waits for the robot's first message, with a timeout.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, EventStatus, LeafSystem

from tipdrake.hardware.egm_session import EgmFault, EgmSession

EGM_FAULT_CODES: tuple[EgmFault, ...] = tuple(EgmFault)  # code = index; NONE is 0


class EgmRobotInterface(LeafSystem):
    def __init__(
        self,
        session: EgmSession,
        period_s: float = 0.004,
        stop_simulation_on_fault: bool = False,
    ):
        """`session` must already be started (its thread answers the robot); this system
        never closes it. With `stop_simulation_on_fault`, an EGM fault ends the simulation
        (EventStatus.ReachedTermination) instead of only showing on `irb120.egm_fault`."""
        super().__init__()
        self._session = session
        self._stop_on_fault = stop_simulation_on_fault
        self._target_port = self.DeclareVectorInputPort("irb120.position", 6)
        # state: q (6), v (6), fault code (1)
        self._state_index = self.DeclareDiscreteState(13)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        for name, start, size in (
            ("irb120.position_measured", 0, 6),
            ("irb120.velocity_estimated", 6, 6),
            ("irb120.egm_fault", 12, 1),
        ):
            self.DeclareVectorOutputPort(
                name,
                size,
                self._make_output(start, size),
                prerequisites_of_calc={self.xd_ticket()},
            )

    @property
    def session(self) -> EgmSession:
        return self._session

    def fault(self, context: Context) -> EgmFault:
        """The fault sampled into `context` (the session's live one: session.status())."""
        code = int(context.get_discrete_state(self._state_index).get_value()[12])
        return EGM_FAULT_CODES[code]

    def _make_output(self, start: int, size: int):
        def calc(context: Context, output: BasicVector) -> None:
            value = context.get_discrete_state(self._state_index).get_value()
            output.SetFromVector(value[start : start + size])

        return calc

    def _sample(self, discrete_state: DiscreteValues) -> EgmFault:
        feedback = self._session.feedback()
        fault = self._session.fault
        value = np.zeros(13)
        value[:6] = feedback.q
        value[6:12] = self._session.velocity()
        value[12] = EGM_FAULT_CODES.index(fault)
        discrete_state.set_value(self._state_index, value)
        return fault

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> EventStatus:
        self._session.wait_for_first_message()  # raises EgmTimeoutError with the address
        self._sample(discrete_state)
        return EventStatus.Succeeded()

    def _update(self, context: Context, discrete_state: DiscreteValues) -> EventStatus:
        if self._target_port.HasValue(context):
            self._session.set_target(self._target_port.Eval(context))
        fault = self._sample(discrete_state)
        if self._stop_on_fault and fault != EgmFault.NONE:
            return EventStatus.ReachedTermination(self, self._session.status().fault_text)
        return EventStatus.Succeeded()
