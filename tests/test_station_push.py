"""A scripted horizontal push tips each object about its far edge, quasistatically.

Physics check of the whole rig (arm, tool, sensor, hydroelastic contacts): the object must
pivot without sliding, and the torque of the MEASURED (tared) finger force about the pivot
must balance the true gravity torque m g (d cos(theta) - z_c sin(theta)) within 5 % of
m g d along the push. The sensor's noise is switched off here (it is tested on its own):
its 0.05 N bias alone is 5 % of the heart's gravity torque. The push runs at 20 mm/s (4x
the paper's 5 mm/s; still quasistatic) and stops at 0.8 theta*.
"""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tipdrake.noise import WrenchNoiseConfig
from tipdrake.objects import models_dir
from tipdrake.station import (
    GetTippingSetup,
    LoadScenario,
    MakeArmPlant,
    MakeStation,
    PlanScriptedPush,
)

G = 9.81
SPEED = 0.02  # m/s
STOP_FRACTION = 0.8  # of theta*
SAMPLE_DT = 0.01  # s


def _push(name):
    scenario = LoadScenario(filename=str(models_dir() / "scenarios" / f"{name}.yaml"))
    scenario.ft_sensor.noise = WrenchNoiseConfig(0, 0, 0, 0, 0, 0)
    setup = GetTippingSetup(scenario)
    push = PlanScriptedPush(scenario, SPEED, STOP_FRACTION * setup.theta_star)

    builder = DiagramBuilder()
    station = builder.AddSystem(MakeStation(scenario))
    source = builder.AddSystem(TrajectorySource(push.q_traj))
    builder.Connect(source.get_output_port(), station.GetInputPort("irb120.position"))
    tare_times = [0.0, 0.1, push.t_move - 0.02, push.t_end + 1.0]
    tare = builder.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold(tare_times, [[0.0, 1.0, 0.0, 0.0]]))
    )
    builder.Connect(tare.get_output_port(), station.GetInputPort("ft_sensor.tare"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_context()
    station_context = station.GetMyContextFromRoot(context)

    plant = station.GetSubsystemByName("plant")
    finger_geometries = set(plant.GetCollisionGeometriesForBody(plant.GetBodyByName("finger")))
    arm, _ = MakeArmPlant(scenario)
    arm_context = arm.CreateDefaultContext()
    sensor = arm.GetFrameByName("ft_sensor")
    X_WO0 = RigidTransform(station.GetOutputPort("object.pose").Eval(station_context))
    p_O_pivot = X_WO0.inverse().multiply(setup.pivot_point_W)
    axis = setup.pivot_axis_W

    rows = []
    while context.get_time() < push.t_end:
        simulator.AdvanceTo(context.get_time() + SAMPLE_DT)
        X_WO = station.GetOutputPort("object.pose").Eval(station_context)
        R_rel = (X_WO.rotation() @ X_WO0.rotation().inverse()).ToAngleAxis()
        theta = R_rel.angle() * np.sign(R_rel.axis() @ axis)
        # Measured force, finger on object, in W: from the sensor frame at MEASURED joints.
        arm.SetPositions(
            arm_context, station.GetOutputPort("irb120.position_measured").Eval(station_context)
        )
        f_S = station.GetOutputPort("ft_sensor.wrench").Eval(station_context)[3:]
        F_W = -sensor.CalcPoseInWorld(arm_context).rotation().multiply(f_S)
        contacts = station.GetOutputPort("contact_results").Eval(station_context)
        p_contact = None
        for i in range(contacts.num_hydroelastic_contacts()):
            surface = contacts.hydroelastic_contact_info(i).contact_surface()
            if {surface.id_M(), surface.id_N()} & finger_geometries:
                p_contact = surface.centroid()
        pivot = X_WO.multiply(p_O_pivot)
        tau = np.nan if p_contact is None else np.cross(p_contact - pivot, F_W) @ axis
        rows.append(
            [
                context.get_time(),
                theta,
                F_W @ setup.push_direction_W,
                tau,
                np.linalg.norm(pivot - setup.pivot_point_W),
            ]
        )
    return setup, push, np.array(rows)


@pytest.fixture(scope="module", params=["box", "heart", "flashlight", "monitor"])
def pushed(request):
    return _push(request.param)


def test_object_tips_to_the_target_without_toppling(pushed):
    setup, _, rows = pushed
    theta_max = rows[:, 1].max()
    assert 0.75 * setup.theta_star < theta_max < 0.85 * setup.theta_star


def test_pivot_does_not_slide(pushed):
    _, _, rows = pushed
    assert rows[:, 4].max() < 1e-3


def test_measured_torque_balances_gravity_within_5_percent(pushed):
    setup, push, rows = pushed
    t, theta, _, tau, _ = rows.T
    tipping = (theta > np.radians(0.5)) & (t < push.t_end - 0.05)
    assert tipping.sum() > 50
    assert not np.isnan(tau[tipping]).any()
    m_g = setup.mass * G
    tau_gravity = m_g * (setup.d * np.cos(theta) - setup.z_c * np.sin(theta))
    error = (tau - tau_gravity)[tipping] / (m_g * setup.d)
    assert np.abs(error).max() < 0.05


def test_force_falls_towards_zero_as_theta_approaches_theta_star(pushed):
    setup, push, rows = pushed
    t, theta, force, _, _ = rows.T
    tipping = (theta > np.radians(0.5)) & (t < push.t_end - 0.05)
    f, th = force[tipping], theta[tipping]
    f_max = force[t < push.t_end - 0.05].max()
    assert f_max > 0.5 * setup.mass * G * setup.d / (setup.push_height)
    assert np.polyfit(th, f, 1)[0] < 0  # falling with theta
    assert f[-1] < 0.35 * f_max  # at 0.8 theta*: about a fifth of the onset force
