"""Safety rules and the SafetyMonitor system: each rule fires on the fault it is for, latches
the first fault with its numbers, and stays silent through realistic nominal trials.

Nominal input sequences come from tipdrake.synthetic.make_trial (quasistatic push-retract
with the DESIGN.md sensor noise), turned into what the monitor sees in the diagram: the
controller's phase, a force-threshold contact flag, a held 30 Hz tilt with its age, and the
predicted theta* (the truth, from 2 s into the push, as the online estimator would give it).
"""

import functools
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.control.safety_envelope import EnvelopeConfig, eta_floor, watchdog_margin
from tipdrake.control.safety_rules import FaultCode, SafetyConfig, SafetyRules
from tipdrake.mechanics import PivotGeometry
from tipdrake.noise import TiltNoiseConfig
from tipdrake.synthetic import SyntheticConfig, SyntheticObject, make_trial
from tipdrake.systems.safety import SafetyMonitor

OBJECTS = {  # the paper's objects (objects.md): mass, z_c, d, face offset, push height
    "box": SyntheticObject(),
    "heart": SyntheticObject(0.219, 0.098, 0.0436, 0.09, 0.18, name="heart"),
    "flashlight": SyntheticObject(0.336, 0.09656, 0.0261, 0.05, 0.173, name="flashlight"),
    "monitor": SyntheticObject(5.04, 0.232, 0.06107, 0.12, 0.475, name="monitor"),
}
PHASE = {"approach": 2.0, "push": 2.0, "retract": 3.0}
CONTACT_FORCE = 0.2  # N, the contact flag's threshold
GEOMETRY = PivotGeometry(np.array([0.66, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.6, 0]))
U = GEOMETRY.push_direction


@functools.cache
def _nominal(
    name: str, seed: int = 3, speed: float = 0.005, tilt_sd_deg: float = 0.2, eta: float = 0.1
):
    obj = OBJECTS[name]
    cfg = SyntheticConfig(eta=eta, speed=speed, tilt=TiltNoiseConfig(sd_deg=tilt_sd_deg))
    trial = make_trial(obj, cfg, seed=seed)
    t = trial.t
    phase = np.array([PHASE.get(p, 0.0) for p in trial.phase])
    phase[(phase == 0.0) & (np.cumsum(phase == 3.0) > 0)] = 4.0  # hold after the retract
    theta = np.empty_like(t)  # held like TagTilt's output, with its age
    age = np.empty_like(t)
    held, t_fresh = 0.0, t[0]
    for i, value in enumerate(trial.theta):
        if np.isfinite(value) and (i == 0 or value != trial.theta[i - 1]):
            held, t_fresh = value, t[i]
        theta[i], age[i] = held, t[i] - t_fresh
    force = np.linalg.norm(trial.force, axis=1)
    t_push = t[np.argmax(phase == 2.0)]
    theta_star = np.where(t > t_push + 2.0, obj.theta_star, np.nan)
    return {
        "t": t,
        "wrench": np.column_stack([np.zeros((len(t), 3)), -trial.force]),
        "theta": theta,
        "tilt_age": age,
        "p_fingertip": trial.p,
        "theta_star": theta_star,
        "phase": phase,
        "contact": (force > CONTACT_FORCE).astype(float),
        "geometry": trial.meta.geometry(),
    }


def _copy(seq: dict) -> dict:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in seq.items()}


def _run(seq: dict, config: SafetyConfig | None = None):
    """Feeds a sequence through fresh rules: (rules, index of the first fault or None, and
    the (fault, reason) returned at every sample)."""
    geometry = seq["geometry"]
    rules = SafetyRules(config or SafetyConfig(), geometry, geometry.push_direction)
    outputs = []
    for i in range(len(seq["t"])):
        outputs.append(
            rules.update(
                seq["t"][i],
                seq["wrench"][i],
                seq["theta"][i],
                seq["tilt_age"][i],
                seq["p_fingertip"][i],
                seq["theta_star"][i],
                seq["phase"][i],
                seq["contact"][i],
            )
        )
    faulted = [i for i, (code, _) in enumerate(outputs) if code != FaultCode.NONE]
    return rules, (faulted[0] if faulted else None), outputs


def _in_push(seq: dict, fraction: float) -> int:
    """Index of the sample `fraction` of the way through the push phase's contact."""
    idx = np.flatnonzero((seq["phase"] == 2.0) & (seq["contact"] > 0))
    return int(idx[int(fraction * (len(idx) - 1))])


def _assert_latched(outputs, first: int, code: FaultCode) -> None:
    assert all(c == FaultCode.NONE for c, _ in outputs[:first])
    assert {o for o in outputs[first:]} == {outputs[first]}
    assert outputs[first][0] == code


@pytest.mark.parametrize(
    "name", [n if n == "box" else pytest.param(n, marks=pytest.mark.slow) for n in OBJECTS]
)
def test_nominal_trial_at_eta_0_1_raises_no_fault(name):
    rules, first, _ = _run(_nominal(name))
    assert first is None, rules.reason
    assert rules.state.slip < 0.9 * SafetyConfig().slip_distance


def test_fast_noisy_nominal_push_at_the_envelopes_eta_raises_no_fault():
    # At 20 mm/s the stop alone takes 1.4 deg of the box's tilt: eta 0.1 (a 1.7 deg gap)
    # is below the floor, which the online estimator would raise it to.
    box = OBJECTS["box"]
    floor = eta_floor(box.theta_star, 0.02, 1.0 / box.push_height, EnvelopeConfig(), 0.0, 0.05)
    assert floor > 0.1
    eta = round(floor + 0.005, 3)
    rules, first, _ = _run(_nominal("box", seed=5, speed=0.02, tilt_sd_deg=0.4, eta=eta))
    assert first is None, rules.reason


def test_force_cap_fires_at_the_spike_and_latches():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.3)
    seq["wrench"][k, 3:] = [35.0, 0.0, -4.0]
    rules, first, outputs = _run(seq)
    assert first == k
    _assert_latched(outputs, first, FaultCode.FORCE_CAP)
    assert rules.reason == "force 35.2 N above the cap 30.0 N"
    assert rules.state.t_fault == seq["t"][k]


def test_force_cap_is_disarmed_outside_push_and_retract():
    seq = _copy(_nominal("box"))
    seq["wrench"][np.isin(seq["phase"], [0.0, 4.0]), 5] = 100.0  # before and after the trial
    assert _run(seq)[1] is None


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_theta_limit_is_absolute(sign):
    seq = _copy(_nominal("box"))
    seq["theta_star"][:] = np.nan  # no prediction: only the absolute cap can act
    k = _in_push(seq, 0.2)
    seq["theta"][k : k + 5] = sign * math.radians(36.0)
    rules, first, outputs = _run(seq)
    assert first == k
    _assert_latched(outputs, first, FaultCode.THETA_LIMIT)
    assert f"tilt {sign * 36.0:.1f} deg beyond the absolute limit 35.0 deg" == rules.reason


def test_theta_star_margin_fires_when_the_prediction_comes_close():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.5)
    theta_k = seq["theta"][k]
    seq["theta_star"][k:] = theta_k + math.radians(0.4)  # within the 0.3 deg base margin + ...
    rules, first, outputs = _run(seq)
    assert first == k
    _assert_latched(outputs, first, FaultCode.THETA_STAR_MARGIN)
    assert rules.reason.startswith(f"tilt {math.degrees(theta_k):.1f} deg within ")
    assert rules.reason.endswith(
        f"deg of the predicted toppling angle {math.degrees(theta_k) + 0.4:.1f} deg "
        f"(margin at {1e3 * rules.state.speed:.1f} mm/s)"
    )


def test_theta_star_margin_stops_a_push_whose_trigger_would_fire_at_theta_star():
    # eta = 0.02: the force trigger would only act ~0.3 deg short of theta*.
    seq = _nominal("monitor", eta=0.02)
    theta_star = OBJECTS["monitor"].theta_star
    rules, first, _ = _run(seq)
    assert rules.fault == FaultCode.THETA_STAR_MARGIN
    z = seq["p_fingertip"][first, 2] - seq["geometry"].pivot_point[2]
    t_capture, tilt = sorted(rules.state.frames, key=lambda frame: frame[1])[1]  # the median
    age = seq["t"][first] - t_capture
    margin = watchdog_margin(theta_star, rules.state.speed, 1.0 / z, SafetyConfig().envelope, age)
    assert tilt > theta_star - margin
    assert seq["phase"][first] == 2.0  # before the trigger's retract
    # The margin covers the base, the prediction's 2 SDs and the stop at the push's speed
    # (5 mm/s at a 0.475 m lever: about 0.1 deg).
    env = SafetyConfig().envelope
    fixed = env.theta_margin + env.prediction_sds * env.theta_star_rel_sd * theta_star
    assert fixed + math.radians(0.05) < margin < fixed + math.radians(0.2)
    assert rules.state.speed == pytest.approx(0.005, rel=0.05)


def test_slip_fires_when_the_object_slides_during_the_push():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.4)
    slide_speed = 0.003  # m/s: the object slides away, the tilt does not follow the finger
    dt = np.clip(seq["t"] - seq["t"][k], 0.0, None)
    seq["p_fingertip"] += np.outer(slide_speed * dt * (seq["phase"] == 2.0), U)
    rules, first, outputs = _run(seq)
    assert first is not None
    _assert_latched(outputs, first, FaultCode.SLIP)
    delay = seq["t"][first] - seq["t"][k]
    config = SafetyConfig()
    assert (config.slip_distance - 0.001) / slide_speed < delay
    assert delay < (config.slip_distance + 0.001) / slide_speed + 3 * config.slip_filter_s
    assert rules.reason.startswith("fingertip advanced 4.")
    assert "mm along the push beyond what the tilt explains (limit 4.0 mm)" in rules.reason


def _steady(n: int, dt: float = 0.002, **signals) -> dict:
    """A sequence of n samples pushing in contact; signals override the defaults (arrays or
    functions of t)."""
    t = np.arange(n) * dt
    rng = np.random.default_rng(0)
    seq = {
        "t": t,
        "wrench": np.column_stack([np.zeros((n, 3)), 2.0 + 0.03 * rng.standard_normal((n, 3))]),
        "theta": np.zeros(n),
        "tilt_age": np.zeros(n),
        "p_fingertip": np.tile([0.55, 0.0, 0.28], (n, 1)),
        "theta_star": np.full(n, np.nan),
        "phase": np.full(n, 2.0),
        "contact": np.ones(n),
        "geometry": GEOMETRY,
    }
    for key, value in signals.items():
        seq[key] = value(t) if callable(value) else np.broadcast_to(value, seq[key].shape).copy()
    return seq


def test_slip_fires_when_the_finger_advances_without_any_tilt():
    # Sliding at onset: the finger pushes on at 5 mm/s, the object never tilts.
    seq = _steady(1500, p_fingertip=lambda t: np.outer(0.005 * t, U) + [0.55, 0.0, 0.28])
    rules, first, outputs = _run(seq)
    _assert_latched(outputs, first, FaultCode.SLIP)
    assert 0.8 < seq["t"][first] < 0.8 + 3 * SafetyConfig().slip_filter_s + 0.05


def test_tipping_about_the_pivot_is_not_slip():
    # The same advance, but with the tilt the rigid face geometry demands: no fault.
    h, standoff = 0.28, 0.11
    theta = np.radians(np.linspace(0.0, 15.0, 2000))
    x = (h * np.sin(theta) - standoff) / np.cos(theta)
    p = GEOMETRY.pivot_point + np.outer(x, U) + [0.0, 0.0, h]
    assert _run(_steady(2000, theta=theta, p_fingertip=p))[1] is None


def test_frozen_wrench_fires_after_stale_wrench_s():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.6)
    seq["wrench"][k:] = seq["wrench"][k]
    rules, first, outputs = _run(seq)
    _assert_latched(outputs, first, FaultCode.WRENCH_STALE)
    assert 0.05 < seq["t"][first] - seq["t"][k] <= 0.05 + 0.0021
    assert rules.reason.startswith("F/T wrench bit-identical for 0.05")
    assert rules.reason.endswith("while pushing (limit 0.050 s): the sensor stream is frozen")


def test_frozen_wrench_is_tolerated_when_retracting_out_of_contact():
    seq = _steady(200, phase=3.0, contact=0.0, wrench=np.zeros(6))
    assert _run(seq)[1] is None
    seq = _steady(200, phase=3.0, contact=1.0, wrench=np.zeros(6))
    assert _run(seq)[0].fault == FaultCode.WRENCH_STALE


def test_lost_joint_feedback_fires_while_pushing_only():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.5)
    seq["p_fingertip"][k:] = seq["p_fingertip"][k]  # the robot link is lost
    rules, first, outputs = _run(seq)
    _assert_latched(outputs, first, FaultCode.FEEDBACK_STALE)
    assert 0.5 < seq["t"][first] - seq["t"][k] <= 0.5 + 0.0021
    assert rules.reason.startswith("fingertip position unchanged for 0.50")
    assert rules.reason.endswith("no new joint feedback, the robot link is lost")
    assert _run(_steady(500, phase=3.0))[1] is None  # a still arm is fine out of the push


def test_stale_tilt_fires_while_pushing_only():
    seq = _copy(_nominal("box"))
    k = _in_push(seq, 0.5)
    seq["tilt_age"][k:] = seq["t"][k:] - seq["t"][k]  # the camera stops delivering
    seq["theta"][k:] = seq["theta"][k]
    rules, first, outputs = _run(seq)
    _assert_latched(outputs, first, FaultCode.TILT_STALE)
    assert seq["tilt_age"][first] > 0.25 >= seq["tilt_age"][first - 1]
    assert rules.reason.startswith("no fresh tilt sample for 0.25")
    assert _run(_steady(500, phase=3.0, tilt_age=lambda t: t))[1] is None


def test_no_tilt_ever_while_pushing_is_stale():
    rules, first, _ = _run(_steady(10, tilt_age=math.inf))
    assert first == 0 and rules.fault == FaultCode.TILT_STALE


@pytest.mark.parametrize(
    "signal, name",
    [
        ("wrench", "ft_sensor.wrench"),
        ("theta", "theta"),
        ("tilt_age", "tilt_age"),
        ("p_fingertip", "fingertip.position"),
        ("theta_star", "theta_star"),
        ("contact", "contact"),
    ],
)
def test_non_finite_input_while_armed_is_a_fault(signal, name):
    seq = _steady(20)
    bad = math.inf if signal == "theta_star" else math.nan  # NaN theta* = no prediction
    if seq[signal].ndim == 2:
        seq[signal][10, -1] = bad
    else:
        seq[signal][10] = bad
    rules, first, outputs = _run(seq)
    assert first == 10
    _assert_latched(outputs, first, FaultCode.BAD_INPUT)
    assert rules.reason.startswith(f"non-finite input: {name}=")


def test_no_prediction_and_unarmed_nan_are_not_faults():
    assert _run(_steady(50, theta_star=math.nan))[1] is None
    assert _run(_steady(50, phase=0.0, wrench=np.full(6, np.nan)))[1] is None
    rules, first, _ = _run(_steady(5, phase=np.array([0.0, 0.0, np.nan, 0.0, 0.0])))
    assert first == 2 and rules.reason == "non-finite input: phase=nan"


def test_config_loads_from_yaml_and_is_validated():
    config = yaml_load_typed(
        schema=SafetyConfig,
        data="force_cap: 20.0\nenvelope:\n  theta_margin: 0.01\n",
        defaults=SafetyConfig(),
    )
    assert config.force_cap == 20.0 and config.envelope.theta_margin == 0.01
    assert config.envelope.decel == SafetyConfig().envelope.decel
    assert config.stale_tilt_s == SafetyConfig().stale_tilt_s
    with pytest.raises(ValueError, match="force_cap"):
        SafetyRules(SafetyConfig(force_cap=0.0), GEOMETRY, U)
    with pytest.raises(ValueError, match="60 deg off"):
        SafetyRules(SafetyConfig(), GEOMETRY, np.array([0.0, 1.0, 0.0]))


def _monitor_diagram(wrench_force: float, wrench_rate: float, phase_switch_t: float = 0.101):
    """SafetyMonitor fed by constant sources, the phase switching from tare to push and the
    push force growing at wrench_rate (N/s; 0: a frozen sensor)."""
    builder = DiagramBuilder()
    monitor = builder.AddSystem(SafetyMonitor(SafetyConfig(), GEOMETRY))
    force = PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0],
        np.array([[0, 0, 0, wrench_force, 0, 0], [0, 0, 0, wrench_force + wrench_rate, 0, 0]]).T,
    )
    wrench_source = builder.AddSystem(TrajectorySource(force))
    builder.Connect(wrench_source.get_output_port(), monitor.GetInputPort("ft_sensor.wrench"))
    constants = {
        "theta": [0.0],
        "tilt_age": [0.0],
        "fingertip.position": [0.55, 0.0, 0.28],
        "theta_star": [math.nan],
        "contact": [1.0],
    }
    for port, value in constants.items():
        source = builder.AddSystem(ConstantVectorSource(np.array(value)))
        builder.Connect(source.get_output_port(), monitor.GetInputPort(port))
    phase = PiecewisePolynomial.ZeroOrderHold([0.0, phase_switch_t, 1.0], [[1.0, 2.0, 2.0]])
    phase_source = builder.AddSystem(TrajectorySource(phase))
    builder.Connect(phase_source.get_output_port(), monitor.GetInputPort("phase"))
    for port in ("abort", "fault_code", "fault_reason"):
        builder.ExportOutput(monitor.GetOutputPort(port), port)
    return builder.Build(), monitor


def _outputs(diagram, context):
    return (
        diagram.GetOutputPort("abort").Eval(context)[0],
        diagram.GetOutputPort("fault_code").Eval(context)[0],
        diagram.GetOutputPort("fault_reason").Eval(context),
    )


def test_monitor_latches_a_force_cap_in_a_diagram():
    diagram, _ = _monitor_diagram(wrench_force=40.0, wrench_rate=1.0)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.101)
    assert _outputs(diagram, simulator.get_context()) == (0.0, 0.0, "")
    simulator.AdvanceTo(0.2)
    assert _outputs(diagram, simulator.get_context()) == (
        1.0,
        float(FaultCode.FORCE_CAP),
        "force 40.1 N above the cap 30.0 N",
    )


def test_monitor_sees_a_constant_wrench_as_a_frozen_sensor_and_resets_with_its_context():
    diagram, monitor = _monitor_diagram(wrench_force=5.0, wrench_rate=0.0)
    simulator = Simulator(diagram)
    fresh = diagram.CreateDefaultContext()
    before = simulator.get_context().Clone()
    simulator.AdvanceTo(0.2)
    code = float(FaultCode.WRENCH_STALE)
    abort, fault, reason = _outputs(diagram, simulator.get_context())
    assert (abort, fault) == (1.0, code)
    assert reason.startswith("F/T wrench bit-identical for 0.102 s while pushing")
    assert _outputs(diagram, before)[:2] == (0.0, 0.0)  # a clone keeps its own memory
    simulator.get_mutable_context().SetTimeStateAndParametersFrom(fresh)
    simulator.Initialize()
    assert _outputs(diagram, simulator.get_context())[:2] == (0.0, 0.0)
    simulator.AdvanceTo(0.2)
    assert _outputs(diagram, simulator.get_context())[:2] == (1.0, code)
    state = monitor.safety_state(monitor.GetMyContextFromRoot(simulator.get_context()))
    assert state.t_fault == pytest.approx(0.102)
