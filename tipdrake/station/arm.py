"""The IRB120 with its wrist F/T sensor and ball finger: the arm-only plant, and IK for push
poses.

Controllers do their kinematics on MakeArmPlant from measured joints, never on the simulated
scene's state, so the same code runs on the real arm.
"""

import functools

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import ModelDirectives, Parser, ProcessModelDirectives
from pydrake.multibody.plant import (
    MultibodyPlant,
)
from pydrake.multibody.tree import Frame, Joint
from pydrake.solvers import Solve

from tipdrake.errors import UsageError
from tipdrake.objects import models_dir
from tipdrake.station.directives import (
    ARM_MODEL,
    TOOL_MODEL,
    TOOL_URL,
    X_FLANGE_SENSOR,
    ArmDirectives,
)
from tipdrake.station.scenario import Scenario

SENSOR_FRAME, FINGERTIP_FRAME = "ft_sensor", "fingertip"


FINGERTIP_RADIUS = 0.013  # m (tool.sdf)


# IK seed for push poses: elbow up, wrist bent down so the finger is horizontal.
NOMINAL_PUSH_SEED = np.array([0.0, 0.5, 0.7, 0.0, -1.2, 0.0])


def make_parser(plant: MultibodyPlant) -> Parser:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    return parser


def drive_arm(plant: MultibodyPlant) -> Joint:
    """The arm's and tool's settings once the directives are processed: gravity off on the
    arm (a real IRB120 compensates its own weight; the tool keeps it, so the untared sensor
    reads the tool's weight as the real one does). Returns the tool's mount weld, whose
    reaction is the F/T sensor's reading."""
    plant.set_gravity_enabled(plant.GetModelInstanceByName(ARM_MODEL), False)
    mount = plant.GetFrameByName(SENSOR_FRAME, plant.GetModelInstanceByName(TOOL_MODEL)).body()
    (weld,) = [
        plant.get_joint(j)
        for j in plant.GetJointIndices()
        if plant.get_joint(j).child_body().index() == mount.index()
    ]
    return weld


def MakeArmPlant(scenario: Scenario) -> tuple[MultibodyPlant, Frame]:
    """Arm + tool only (no table, no object), finalized: for FK/IK from measured joints.

    Returns (plant, fingertip_frame); the sensor frame is plant.GetFrameByName("ft_sensor").
    One plant per robot base pose is kept and shared: a finalized plant does not change,
    every user makes its own context, and parsing the arm costs a tenth of a second.
    """
    X_WBase = scenario.robot_base.GetDeterministicValue()
    return _arm_plant(tuple(X_WBase.GetAsMatrix4().ravel()))


@functools.lru_cache(maxsize=8)
def _arm_plant(X_WBase: tuple[float, ...]) -> tuple[MultibodyPlant, Frame]:
    plant = MultibodyPlant(0.0)
    pose = RigidTransform(np.reshape(X_WBase, (4, 4)))
    directives = ModelDirectives(directives=ArmDirectives(pose))
    ProcessModelDirectives(directives, plant, make_parser(plant))
    drive_arm(plant)
    plant.Finalize()
    return plant, plant.GetFrameByName(FINGERTIP_FRAME)


def GetSensorToFingertip(scenario: Scenario | None = None) -> RigidTransform:
    """X_SF, the fixed pose of the fingertip (ball centre) frame in the sensor frame."""
    plant, fingertip = MakeArmPlant(scenario or Scenario())
    context = plant.CreateDefaultContext()
    return fingertip.CalcPose(context, plant.GetFrameByName(SENSOR_FRAME))


def GetToolMass() -> float:
    """Mass beyond the F/T weld (sensor body and finger), kg: a sensor at the flange reads
    m_tool a on top of the contact force whenever the tool accelerates."""
    plant = MultibodyPlant(0.0)
    (tool,) = make_parser(plant).AddModels(url=TOOL_URL)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    return float(sum(plant.get_body(b).get_mass(context) for b in plant.GetBodyIndices(tool)))


def PushOrientation(push_direction_W: np.ndarray) -> RotationMatrix:
    """R_WS of the sensor while pushing: tool axis (S z) along the push, S x pointing down."""
    yaw = np.arctan2(push_direction_W[1], push_direction_W[0])
    return RotationMatrix.MakeZRotation(yaw) @ X_FLANGE_SENSOR.rotation()


def SolveFingertipIK(
    plant: MultibodyPlant,
    fingertip_frame,
    p_WF: np.ndarray,
    R_WS: RotationMatrix,
    q_seed: np.ndarray,
    position_tol: float = 1e-5,
    orientation_tol: float = 1e-4,
    prefer_orientation: bool = False,
    joint_margin: float = 0.0,
) -> np.ndarray:
    """Joint angles (6,) putting the fingertip at p_WF with the sensor frame within
    orientation_tol (rad) of R_WS.

    plant comes from MakeArmPlant. prefer_orientation: also pull the orientation towards
    R_WS, so a wide tolerance (a tool cone) is used only as far as reach needs it. Raises
    UsageError when the pose is out of reach. joint_margin (rad): keep every joint this far
    inside its limits (differential IK cannot move a joint pressed against one).
    """
    ik = InverseKinematics(plant)
    tol = np.full(3, position_tol)
    ik.AddPositionConstraint(
        fingertip_frame, np.zeros(3), plant.world_frame(), p_WF - tol, p_WF + tol
    )
    ik.AddOrientationConstraint(
        plant.world_frame(),
        R_WS,
        plant.GetFrameByName(SENSOR_FRAME),
        RotationMatrix(),
        orientation_tol,
    )
    if prefer_orientation:
        ik.AddOrientationCost(
            plant.world_frame(), R_WS, plant.GetFrameByName(SENSOR_FRAME), RotationMatrix(), 1.0
        )
    q = ik.q()
    if joint_margin > 0.0:
        lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
        ik.prog().AddBoundingBoxConstraint(lo + joint_margin, hi - joint_margin, q)
    ik.prog().AddQuadraticErrorCost(np.eye(len(q)) * 1e-3, q_seed, q)
    ik.prog().SetInitialGuess(q, q_seed)
    result = Solve(ik.prog())
    if not result.is_success():
        raise UsageError(f"fingertip position {np.round(p_WF, 4)} m is out of the arm's reach")
    return result.GetSolution(q)
