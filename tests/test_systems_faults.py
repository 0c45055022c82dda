"""The injected-fault systems: a pass-through until `delay_s` after the push starts, then
the fault, then (for a timed fault) the pass-through again."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from tipdrake.control.push_logic import Phase
from tipdrake.faults import FaultKind, InjectedFault
from tipdrake.systems.faults import LinkFault, TiltFault, WrenchFault

PERIOD = 0.002
PUSH_AT = 0.1  # s: the phase source enters PUSH here


class _Ramp(LeafSystem):
    """A signal that changes every instant (a freeze must be visible), and a phase that
    enters PUSH at PUSH_AT and leaves it at `push_end`."""

    def __init__(self, size: int, push_end: float = math.inf):
        super().__init__()
        self.DeclareVectorOutputPort(
            "y", size, lambda c, o: o.SetFromVector(np.full(size, 1.0 + c.get_time()))
        )
        phase = lambda t: Phase.PUSH if PUSH_AT <= t < push_end else Phase.TARE  # noqa: E731
        self.DeclareVectorOutputPort("phase", 1, lambda c, o: o.SetAtIndex(0, phase(c.get_time())))


def _wrench_run(fault: InjectedFault, times, push_end=math.inf):
    builder = DiagramBuilder()
    src = builder.AddSystem(_Ramp(6, push_end))
    sys = builder.AddSystem(WrenchFault(fault, PERIOD))
    builder.Connect(src.GetOutputPort("y"), sys.GetInputPort("ft_sensor.wrench"))
    builder.Connect(src.GetOutputPort("phase"), sys.GetInputPort("phase"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        ctx = sys.GetMyContextFromRoot(root)
        out.append(sys.GetOutputPort("ft_sensor.wrench").Eval(ctx).copy())
    return np.array(out), sys.reached(sys.GetMyContextFromRoot(root))


def test_a_freeze_holds_the_last_reading_from_its_onset():
    fault = InjectedFault(FaultKind.FT_FREEZE, delay_s=0.2)
    w, reached = _wrench_run(fault, [0.25, 0.29, 0.4, 0.6])
    np.testing.assert_array_equal(w[0], np.full(6, 1.25))  # before the onset (0.3 s)
    assert np.all(w[2] == w[3]) and w[2][0] == pytest.approx(1.3 - PERIOD, abs=1e-9)  # held
    assert reached


def test_a_spike_adds_its_force_for_its_duration_only():
    fault = InjectedFault(FaultKind.FT_SPIKE, 0.1, 0.01, 20.0, (0.0, 0.6, 0.8))
    w, _ = _wrench_run(fault, [0.195, 0.205, 0.215])
    np.testing.assert_allclose(w[0], np.full(6, 1.195))
    np.testing.assert_allclose(w[1][:3], np.full(3, 1.205))  # torques untouched
    np.testing.assert_allclose(w[1][3:], 1.205 + np.array([0.0, 12.0, 16.0]))
    np.testing.assert_allclose(w[2], np.full(6, 1.215))


def test_a_fault_timed_after_the_push_is_not_reached():
    fault = InjectedFault(FaultKind.FT_FREEZE, delay_s=0.5)
    w, reached = _wrench_run(fault, [0.3, 0.9], push_end=0.3)
    assert not reached
    np.testing.assert_allclose(w[1], np.full(6, 1.9))  # no onset after the push: live


@pytest.mark.parametrize("kind", [FaultKind.TAG_DROPOUT, FaultKind.CAMERA_STALL])
def test_tilt_faults_hold_the_frame_with_a_growing_age(kind):
    builder = DiagramBuilder()
    src = builder.AddSystem(_Ramp(1))
    visible = builder.AddSystem(ConstantVectorSource([1.0]))
    age = builder.AddSystem(ConstantVectorSource([0.03]))
    sys = builder.AddSystem(TiltFault(InjectedFault(kind, 0.1, 0.2), PERIOD))
    builder.Connect(src.GetOutputPort("y"), sys.GetInputPort("theta"))
    builder.Connect(visible.get_output_port(), sys.GetInputPort("tag_visible"))
    builder.Connect(age.get_output_port(), sys.GetInputPort("tilt_age"))
    builder.Connect(src.GetOutputPort("phase"), sys.GetInputPort("phase"))
    simulator = Simulator(builder.Build())
    ctx = sys.GetMyContextFromRoot(simulator.get_mutable_context())

    def read():
        return [sys.GetOutputPort(p).Eval(ctx)[0] for p in ("theta", "tag_visible", "tilt_age")]

    simulator.AdvanceTo(0.25)
    theta, vis, a = read()
    assert theta == pytest.approx(1.2 - PERIOD, abs=1e-9)  # the last frame before the onset
    assert vis == (0.0 if kind == FaultKind.TAG_DROPOUT else 1.0)
    assert a == pytest.approx(0.25 - (1.2 - PERIOD - 1.0 - 0.03), abs=1e-9)
    simulator.AdvanceTo(0.45)  # the fault lasted 0.2 s: live again
    assert read() == pytest.approx([1.45, 1.0, 0.03])


def test_a_lost_link_holds_the_command_and_the_feedback():
    builder = DiagramBuilder()
    command, measured = builder.AddSystem(_Ramp(6)), builder.AddSystem(_Ramp(6))
    sys = builder.AddSystem(LinkFault(InjectedFault(FaultKind.LINK_LOSS, delay_s=0.1), PERIOD))
    builder.Connect(command.GetOutputPort("y"), sys.GetInputPort("irb120.position"))
    builder.Connect(measured.GetOutputPort("y"), sys.GetInputPort("irb120.position_measured"))
    builder.Connect(command.GetOutputPort("phase"), sys.GetInputPort("phase"))
    simulator = Simulator(builder.Build())
    ctx = sys.GetMyContextFromRoot(simulator.get_mutable_context())

    def read():
        return [
            sys.GetOutputPort(p).Eval(ctx)[0]
            for p in ("irb120.position", "irb120.position_measured")
        ]

    simulator.AdvanceTo(0.15)
    assert read() == pytest.approx([1.15, 1.15])
    simulator.AdvanceTo(0.25)
    held = read()
    assert held == pytest.approx([1.2 - PERIOD] * 2, abs=1e-9)
    simulator.AdvanceTo(2.0)
    assert read() == held and sys.reached(ctx)
