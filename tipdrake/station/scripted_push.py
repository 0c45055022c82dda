"""An open-loop push along a Cartesian line, for tests, benchmarks and demos that need the
motion without force feedback."""

from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.objects import (
    TippingSetup,
)
from tipdrake.station.arm import FINGERTIP_RADIUS, MakeArmPlant, PushOrientation, SolveFingertipIK
from tipdrake.station.placement import GetTippingSetup, ResolveScenario
from tipdrake.station.scenario import Scenario


def TravelToTilt(setup: TippingSetup, theta: float) -> float:
    """Fingertip travel along the push from first contact until the object tilts by theta.

    Rigid geometry, flat near face: the contact starts `lever` behind the pivot (along the
    push) at height h above it, and the finger keeps that height while the face turns.
    """
    u = setup.push_direction_W
    lever = float((setup.pivot_point_W - setup.p_W_near_face) @ u)
    h = setup.push_height - setup.pivot_point_W[2]
    z_on_face = (h - lever * np.sin(theta)) / np.cos(theta)
    return float(-lever * np.cos(theta) + z_on_face * np.sin(theta) + lever)


@dataclass
class ScriptedPush:
    """An open-loop push (no force feedback) for tests, benchmarks and demos."""

    q_traj: PiecewisePolynomial  # the 6 joint angles over time
    t_move: float  # the finger starts moving (the sensor is tared before)
    t_contact: float  # nominal first contact
    t_end: float  # the finger stops


def PlanScriptedPush(
    scenario: Scenario,
    speed: float,
    theta_target: float,
    standoff: float = 0.01,
    t_hold: float = 0.3,
    step: float = 0.005,
) -> ScriptedPush:
    """Joint trajectory: hold at the start pose, then move the fingertip along the push at
    constant speed, height and orientation until the object should tilt by theta_target.

    The Cartesian line is solved with InverseKinematics every `step` metres and splined with
    continuous accelerations: corners at the knots would shake the tool, and its inertia
    shows up in the F/T reading.
    """
    scenario = ResolveScenario(scenario)
    setup = GetTippingSetup(scenario)
    plant, fingertip = MakeArmPlant(scenario)
    u = setup.push_direction_W
    R_WS = PushOrientation(u)
    p_start = setup.p_W_near_face - (FINGERTIP_RADIUS + standoff) * u
    travel = standoff + TravelToTilt(setup, theta_target)
    n = max(2, int(np.ceil(travel / step)) + 1)
    q = np.asarray(scenario.q0, dtype=float)
    times, knots = [], []
    for s in np.linspace(0.0, travel, n):
        q = SolveFingertipIK(plant, fingertip, p_start + s * u, R_WS, q)
        knots.append(q)
        times.append(t_hold + s / speed)
    knots = np.array(knots).T
    dt = times[1] - times[0]
    v_start, v_end = (knots[:, 1] - knots[:, 0]) / dt, (knots[:, -1] - knots[:, -2]) / dt
    q_traj = PiecewisePolynomial.FirstOrderHold([0.0, t_hold], knots[:, [0, 0]])
    q_traj.ConcatenateInTime(
        PiecewisePolynomial.CubicWithContinuousSecondDerivatives(times, knots, v_start, v_end)
    )
    t_end = times[-1]
    return ScriptedPush(q_traj, t_hold, t_hold + standoff / speed, t_end)
