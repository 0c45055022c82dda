"""Fault injection for tests and campaigns: pass-through systems that fail on cue.

A frozen F/T stream (a stuck driver, a dead cable behind a buffering box) repeats the last
reading bit for bit; the safety monitor must notice. FreezeAfter is inserted by
TrialConfig.freeze_wrench_at; WrenchFault and TiltFault and LinkFault by
TrialConfig.fault (tipdrake.faults.InjectedFault), timed from the start of the push.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from tipdrake.control.push_logic import Phase
from tipdrake.faults import LINK_FAULTS, TILT_FAULTS, WRENCH_FAULTS, FaultKind, InjectedFault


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


class _FaultSystem(LeafSystem):
    """What the fault systems share: the fault, timed from the push. A periodic update
    latches when the controller entered PUSH and when the fault's onset came; the onset
    comes only while the push is still on (a fault timed after the retract never happens).
    The phase is read in the update, never in an output, so a fault adds no feedthrough
    from the controller."""

    def __init__(self, fault: InjectedFault, period_s: float):
        super().__init__()
        self._fault = fault
        self._phase = self.DeclareVectorInputPort("phase", 1)
        self._clock = self.DeclareDiscreteState([math.inf, math.inf])  # push start, onset

    def _latch(self, context, discrete_state) -> float:
        """Update the clock in `discrete_state`; returns the onset time (inf: none yet)."""
        clock = discrete_state.get_mutable_vector(self._clock)
        start, onset = context.get_discrete_state(self._clock).get_value()
        t = context.get_time()
        if int(round(self._phase.Eval(context)[0])) == int(Phase.PUSH):
            if math.isinf(start):
                start = t
                clock.SetAtIndex(0, t)
            if math.isinf(onset) and t - start >= self._fault.delay_s - 1e-9:
                onset = t
                clock.SetAtIndex(1, t)
        return onset

    def _on(self, t: float, onset: float) -> bool:
        return onset <= t < onset + self._fault.duration_s

    def _active(self, context) -> bool:
        onset = context.get_discrete_state(self._clock).GetAtIndex(1)
        return self._on(context.get_time(), onset)

    def reached(self, context) -> bool:
        """Whether the fault's onset came (the push lasted until it)."""
        return math.isfinite(context.get_discrete_state(self._clock).GetAtIndex(1))


class WrenchFault(_FaultSystem):
    """The wrench, passed through, frozen (FT_FREEZE) or with a force spike added (FT_SPIKE)
    while `fault` is active. Sampled at the sensor's period so a freeze holds a real reading."""

    def __init__(self, fault: InjectedFault, period_s: float):
        if fault.kind not in WRENCH_FAULTS:
            raise ValueError(f"{fault.kind.value} is not a wrench fault")
        super().__init__(fault, period_s)
        self._u = self.DeclareVectorInputPort("ft_sensor.wrench", 6)
        self._held = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        prerequisites = {self._u.ticket(), self.xd_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("ft_sensor.wrench", 6, self._calc, prerequisites)

    def _update(self, context, discrete_state) -> None:
        onset = self._latch(context, discrete_state)
        if not self._on(context.get_time(), onset):
            discrete_state.get_mutable_vector(self._held).SetFromVector(self._u.Eval(context))

    def _calc(self, context, output: BasicVector) -> None:
        w = np.array(self._u.Eval(context), dtype=float)
        if self._active(context):
            if self._fault.kind == FaultKind.FT_FREEZE:
                w = context.get_discrete_state(self._held).get_value().copy()
            else:
                w[3:] += self._fault.magnitude * np.asarray(self._fault.direction)
        output.SetFromVector(w)


class TiltFault(_FaultSystem):
    """theta, tag_visible and tilt_age passed through, or, while `fault` is active, the
    last frame held with its age growing: TAG_DROPOUT reports the tag not visible,
    CAMERA_STALL keeps reporting the stale frame as visible (a stalled camera says nothing)."""

    def __init__(self, fault: InjectedFault, period_s: float):
        if fault.kind not in TILT_FAULTS:
            raise ValueError(f"{fault.kind.value} is not a tilt fault")
        super().__init__(fault, period_s)
        self._theta = self.DeclareVectorInputPort("theta", 1)
        self._visible = self.DeclareVectorInputPort("tag_visible", 1)
        self._age = self.DeclareVectorInputPort("tilt_age", 1)
        # held theta, visible, and the time of the held frame's capture
        self._held = self.DeclareDiscreteState([0.0, 0.0, 0.0])
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        ports = (self._theta, self._visible, self._age)
        prerequisites = {p.ticket() for p in ports} | {self.xd_ticket(), self.time_ticket()}
        for k, name in enumerate(("theta", "tag_visible", "tilt_age")):
            self.DeclareVectorOutputPort(
                name, 1, lambda c, o, k=k: o.SetAtIndex(0, self._value(c)[k]), prerequisites
            )

    def _update(self, context, discrete_state) -> None:
        onset = self._latch(context, discrete_state)
        if not self._on(context.get_time(), onset):
            captured = context.get_time() - self._age.Eval(context)[0]
            frame = [self._theta.Eval(context)[0], self._visible.Eval(context)[0], captured]
            discrete_state.get_mutable_vector(self._held).SetFromVector(frame)

    def _value(self, context) -> tuple[float, float, float]:
        if not self._active(context):
            return (
                self._theta.Eval(context)[0],
                self._visible.Eval(context)[0],
                self._age.Eval(context)[0],
            )
        theta, visible, captured = context.get_discrete_state(self._held).get_value()
        if self._fault.kind == FaultKind.TAG_DROPOUT:
            visible = 0.0
        return theta, visible, context.get_time() - captured


class LinkFault(_FaultSystem):
    """The robot link, passed through, or lost (LINK_LOSS) from the fault's onset: the arm
    holds the last command that reached it (what a robot does when its stream stops), and
    the controller side keeps the last joint feedback it received."""

    def __init__(self, fault: InjectedFault, period_s: float):
        if fault.kind not in LINK_FAULTS:
            raise ValueError(f"{fault.kind.value} is not a link fault")
        super().__init__(fault, period_s)
        names = ("irb120.position", "irb120.position_measured")
        self._inputs = [self.DeclareVectorInputPort(name, 6) for name in names]
        self._held = self.DeclareDiscreteState(12)  # last command, last feedback
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        for k, (name, port) in enumerate(zip(names, self._inputs, strict=True)):
            prerequisites = {port.ticket(), self.xd_ticket(), self.time_ticket()}
            self.DeclareVectorOutputPort(
                name, 6, lambda c, o, k=k: o.SetFromVector(self._value(c, k)), prerequisites
            )

    def _update(self, context, discrete_state) -> None:
        onset = self._latch(context, discrete_state)
        if not self._on(context.get_time(), onset):
            held = np.concatenate([port.Eval(context) for port in self._inputs])
            discrete_state.get_mutable_vector(self._held).SetFromVector(held)

    def _value(self, context, k: int) -> np.ndarray:
        if not self._active(context):
            return self._inputs[k].Eval(context)
        return context.get_discrete_state(self._held).get_value()[6 * k : 6 * k + 6]
