"""Where the object stands and where the push starts: the scenario's automatic fields
(object_pose, q0) and the tipping setup at that pose.

They are computed from the scenario alone, so every system that needs the pose (the camera,
its worker renderer, the estimator's sidecar) finds the same one.
"""

import copy

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from tipdrake.errors import UsageError
from tipdrake.objects import (
    TippingSetup,
    derive_tipping_setup,
    resting_offset_z,
)
from tipdrake.station.arm import (
    FINGERTIP_RADIUS,
    NOMINAL_PUSH_SEED,
    MakeArmPlant,
    PushOrientation,
    SolveFingertipIK,
)
from tipdrake.station.scenario import PlanarPose, Scenario, WithStationFields

START_CLEARANCE = 1e-6  # m between the object's bottom and the slab at t = 0


def pose_transform(pose: PlanarPose) -> RigidTransform:
    return RigidTransform(RotationMatrix.MakeZRotation(pose.yaw), [pose.x, pose.y, 0.0])


def _setup_at(scenario: Scenario, pose: PlanarPose) -> TippingSetup:
    return derive_tipping_setup(
        scenario.object,
        pose_transform(pose),
        push_direction_W=scenario.push_direction_W,
        push_height=scenario.push_height,
        table_z=scenario.table_top_z,
    )


def with_object_pose(scenario: Scenario) -> Scenario:
    """A copy whose object_pose is filled in (pivot `pivot_distance` in front of the base),
    the station's models in its directives read into the named fields (WithStationFields)."""
    resolved = copy.deepcopy(WithStationFields(scenario))
    if resolved.object_pose is None:
        at_origin = _setup_at(resolved, PlanarPose(yaw=resolved.push_yaw))
        base_xy = resolved.robot_base.GetDeterministicValue().translation()[:2]
        pivot_xy = base_xy + resolved.pivot_distance * resolved.push_direction_W[:2]
        x, y = pivot_xy - at_origin.pivot_point_W[:2]
        resolved.object_pose = PlanarPose(x=float(x), y=float(y), yaw=resolved.push_yaw)
    return resolved


def ResolveScenario(scenario: Scenario) -> Scenario:
    """A copy with the automatic fields filled: object_pose and q0 (the push-start pose)."""
    resolved = with_object_pose(scenario)
    if resolved.q0 is None:
        if not resolved.start_gap > 0.0:
            raise UsageError(f"start_gap must be a positive length, got {resolved.start_gap}")
        resolved.q0 = PushStartConfiguration(resolved, standoff=resolved.start_gap).tolist()
    return resolved


def GetTippingSetup(scenario: Scenario) -> TippingSetup:
    """The object's tipping setup (pivot, d, pushed face...) at the scenario's pose."""
    resolved = with_object_pose(scenario)
    return _setup_at(resolved, resolved.object_pose)


def PushStartConfiguration(
    scenario: Scenario,
    standoff: float = 0.01,
    q_seed: np.ndarray | None = None,
    tool_cone: float = 0.0,
    joint_margin: float = 0.0,
) -> np.ndarray:
    """q with the finger horizontal along the push, its ball `standoff` m behind the face.

    tool_cone > 0 (rad) lets the tool tilt up to that angle from horizontal where reach
    needs it: the ball's contact normal is the face's whatever the tool's direction, so the
    push is the same (the F/T reading is rotated into W with the measured orientation).
    joint_margin: as for SolveFingertipIK.
    """
    setup = GetTippingSetup(scenario)
    plant, fingertip = MakeArmPlant(scenario)
    p_WF = setup.p_W_near_face - (FINGERTIP_RADIUS + standoff) * setup.push_direction_W
    if q_seed is None:
        q_seed = NOMINAL_PUSH_SEED if scenario.q0 is None else scenario.q0
    seed = np.asarray(q_seed, dtype=float)
    R_WS = PushOrientation(setup.push_direction_W)
    if tool_cone <= 0.0:
        return SolveFingertipIK(plant, fingertip, p_WF, R_WS, seed, joint_margin=joint_margin)
    return SolveFingertipIK(
        plant,
        fingertip,
        p_WF,
        R_WS,
        seed,
        orientation_tol=tool_cone,
        prefer_orientation=True,
        joint_margin=joint_margin,
    )


def resting_object_pose(scenario: Scenario, geometry) -> RigidTransform:
    """X_WO at t = 0: the resolved planar pose, lowest collision point START_CLEARANCE above
    the table top."""
    X_WO = pose_transform(scenario.object_pose)
    z = scenario.table_top_z - resting_offset_z(geometry) + START_CLEARANCE
    X_WO.set_translation([X_WO.translation()[0], X_WO.translation()[1], z])
    return X_WO
