"""NetFtSensor: an ATI Net F/T as a Drake system with the simulated sensor's ports.

Output `ft_sensor.wrench` (6: torque then force, sensor frame, N m and N, tared) and
`ft_sensor.stale` (1: 1.0 while the driver has no fresh healthy record); input
`ft_sensor.tare` (1: while > 0.5 fresh readings are averaged into the offset, on release the
offset freezes; wrench_tare.py). Readings are sampled from the driver's receive thread into
discrete state at `period_s`; only records with a new rdt_sequence count towards a tare, so a
stalled stream cannot skew the offset. At initialization it starts the stream (retried).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, EventStatus, LeafSystem

from tipdrake.hardware.netft_driver import NetFtDriver
from tipdrake.hardware.wrench_tare import TareState, update_tare

# discrete state layout
_WRENCH = slice(0, 6)  # tared output
_OFFSET = slice(6, 12)
_TOTAL = slice(12, 18)
_COUNT = 18
_STALE = 19
_LAST_SEQUENCE = 20  # rdt_sequence of the last reading used (-1: none)
_SIZE = 21


class NetFtSensor(LeafSystem):
    def __init__(self, driver: NetFtDriver, period_s: float = 0.002):
        """`driver` is started here at initialization; the caller stops it on shutdown."""
        super().__init__()
        self._driver = driver
        self._tare_port = self.DeclareVectorInputPort("ft_sensor.tare", 1)
        initial = np.zeros(_SIZE)
        initial[_STALE] = 1.0
        initial[_LAST_SEQUENCE] = -1.0
        self._state_index = self.DeclareDiscreteState(initial)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "ft_sensor.wrench", 6, self._calc_wrench, prerequisites_of_calc={self.xd_ticket()}
        )
        self.DeclareVectorOutputPort(
            "ft_sensor.stale", 1, self._calc_stale, prerequisites_of_calc={self.xd_ticket()}
        )

    @property
    def driver(self) -> NetFtDriver:
        return self._driver

    def _calc_wrench(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state_index).get_value()[_WRENCH])

    def _calc_stale(self, context: Context, output: BasicVector) -> None:
        value = context.get_discrete_state(self._state_index).get_value()
        output.SetFromVector([value[_STALE]])

    def _initialize(self, context: Context, discrete_state: DiscreteValues) -> EventStatus:
        self._driver.start()  # raises NetFtTimeoutError naming the address
        self._update(context, discrete_state)
        return EventStatus.Succeeded()

    def _update(self, context: Context, discrete_state: DiscreteValues) -> EventStatus:
        value = context.get_discrete_state(self._state_index).get_value().copy()
        taring = self._tare_port.HasValue(context) and self._tare_port.Eval(context)[0] > 0.5
        tare = TareState(value[_OFFSET], value[_TOTAL], int(value[_COUNT]))
        reading = self._driver.latest()
        if reading is not None and reading.rdt_sequence == value[_LAST_SEQUENCE]:
            reading = None  # nothing new since the last sample
        tare = update_tare(tare, None if reading is None else reading.wrench, taring)
        if reading is not None:
            value[_WRENCH] = reading.wrench - tare.offset
            value[_LAST_SEQUENCE] = reading.rdt_sequence
        value[_OFFSET], value[_TOTAL], value[_COUNT] = tare.offset, tare.total, tare.count
        value[_STALE] = 1.0 if self._driver.is_stale() else 0.0
        discrete_state.set_value(self._state_index, value)
        return EventStatus.Succeeded()
