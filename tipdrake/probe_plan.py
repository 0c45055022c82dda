"""Planning a probe: where the object stands and which of its faces the arm can push.

A probe pushes several side faces of one object, each tipping it about the opposite bottom
edge (tipdrake.estimation.probe_fit turns the pushes into m and the 3-D CoM). Every push
is checked before anything moves:

- a pivot on the push line: the base's contact along the pivot line straddles the push line
  through the CoM (tipdrake.objects.pivot_support), or the object rolls sideways as it
  tips (the side of a heart rests on one lobe);
- a flat face: the pushed face's profile in the push plane, read FACE_DZ above and below
  the push point, straight within FACE_CURVATURE and upright within FACE_SLOPE. The
  contact kinematics (the tilt from the fingertip's travel) and the safety monitor's slip
  check assume a flat upright face; on a curved one the slip check stops the push;
- reach: the push-start pose, solved by IK with the tool allowed to tilt within
  `tool_cone` of horizontal, then PATH_SAMPLES poses along the longest push (to theta*)
  with that start orientation, each seeded by the last as differential IK follows it, and
  every joint JOINT_MARGIN inside its limits (differential IK sticks at a limit). The ball's
  contact normal is the face's whichever way the tool points, so a tilted tool pushes the
  same way and only reach changes;
- the force: F_tip (tipdrake.mechanics.onset_verdict) at most FORCE_CAP_SHARE of the safety
  monitor's force cap, the rest left for the force noise and the contact's dynamics;
- tipping before sliding, with onset_verdict's margin;
- theta* below the safety monitor's absolute tilt cap, or the push would be stopped by the
  cap before the retract;
- eta against the floor the theta* watchdog can guarantee for the face
  (tipdrake.closed_loop.check_eta): raised to it with a note, or the face refused.

The object's placement is searched along the line in front of the robot base, as it is and
turned a quarter: the one with the most pushable faces wins, and of those the one whose
tool tilts least (the object unturned on a tie). A face that fails keeps its reason, so
the plan can say what was left out and why. In simulation the model gives the object's
mass for the force check; the safety monitor's cap holds in any case.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from tipdrake.closed_loop import TrialConfig, check_eta
from tipdrake.control.safety_rules import SafetyConfig
from tipdrake.errors import UsageError
from tipdrake.eta import DEFAULT_ETA
from tipdrake.mechanics import onset_verdict
from tipdrake.objects import TippingSetup, face_profile, pivot_support
from tipdrake.probe import Width
from tipdrake.station import (
    FINGERTIP_RADIUS,
    SENSOR_FRAME,
    GetTippingSetup,
    MakeArmPlant,
    PlanarPose,
    PushOrientation,
    PushStartConfiguration,
    Scenario,
    SolveFingertipIK,
    TravelToTilt,
)
from tipdrake.station.placement import pose_transform

# Push yaw (rad about z) for each face, named by its outward normal in W at rest: the "-y"
# face looks towards -y and is pushed along +y.
FACE_YAWS = {"-y": math.pi / 2, "+y": -math.pi / 2, "-x": 0.0, "+x": math.pi}
OPPOSITE = {"-y": "+y", "+y": "-y", "-x": "+x", "+x": "-x"}
DEFAULT_FACES = ("-y", "+y", "-x")
TOOL_CONE = math.radians(30.0)  # the tool may tilt this far from horizontal
PATH_SAMPLES = 8  # IK checks along each push, start to theta* (a sample every 7-35 mm)
FORCE_CAP_SHARE = 0.8
JOINT_MARGIN = math.radians(5.0)  # every joint this far inside its limits, start and end
FACE_DZ = 0.01  # m above and below the push point where the face's profile is read
FACE_CURVATURE = 0.0005  # m, off a straight profile over +-FACE_DZ
FACE_SLOPE = math.tan(math.radians(5.0))  # off upright
PIVOT_SPAN_SLACK = 0.001  # m: the base's contact on the pivot line may end this short of it
# Candidate placements: the object's model frame at x (m) in front of the base, y = 0,
# turned by each yaw (rad): a face that cannot be pushed may be pushable turned a quarter.
PLACEMENT_X = tuple(np.round(np.arange(0.35, 0.5501, 0.025), 3))
PLACEMENT_YAW = (0.0, math.pi / 2)


def parse_faces(text: str) -> tuple[str, ...]:
    """'-y,+y,-x' as a tuple of distinct face names; UsageError naming a bad one."""
    faces = tuple(f.strip() for f in text.split(",") if f.strip())
    for face in faces:
        if face not in FACE_YAWS:
            raise UsageError(f"--faces: unknown face {face!r} (use -x, +x, -y, +y)")
    if len(set(faces)) != len(faces) or len(faces) < 2:
        raise UsageError(f"--faces {text}: name at least two different faces")
    return faces


@dataclass
class FacePlan:
    """One face's push: its resolved scenario (q0 set) where pushable, else the reason."""

    face: str
    scenario: Scenario
    setup: TippingSetup | None = None
    tool_tilt: float = math.nan  # rad, tool direction from horizontal at the start pose
    force: float = math.nan  # N, F_tip
    eta: float = math.nan  # the eta this push runs at
    note: str = ""  # set when eta was raised to the watchdog's floor
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


@dataclass
class ProbePlan:
    object: str
    placement: PlanarPose
    faces: list[FacePlan] = field(default_factory=list)
    controller: str = "mpc"

    @property
    def pushable(self) -> list[FacePlan]:
        return [f for f in self.faces if f.ok]

    def refusal(self) -> str:
        """Why no probe can run ('' if one can): m needs two opposite faces pushed."""
        names = {f.face for f in self.pushable}
        if any(OPPOSITE[n] in names for n in names):
            return ""
        left = "; ".join(f"{f.face}: {f.reason}" for f in self.faces if not f.ok)
        return "no two opposite faces can be pushed" + (f" ({left})" if left else "")

    def widths(self, sd: float, rng: np.random.Generator | None = None) -> list[Width]:
        """Widths between the pivot edges of each pushable opposite pair, as a ruler gives
        them: the model's, plus a draw of the ruler's error when rng is given."""
        pushed = self.pushable
        out = []
        for i, a in enumerate(pushed):
            for j in range(i + 1, len(pushed)):
                b = pushed[j]
                if OPPOSITE[a.face] != b.face:
                    continue
                width = float(
                    (a.setup.pivot_point_W - b.setup.pivot_point_W) @ a.setup.push_direction_W
                )
                if rng is not None and sd > 0:
                    width += float(rng.normal(0.0, sd))
                out.append(Width(i, j, width, sd))
        return out

    def lines(self) -> list[str]:
        """The plan as printed before anything moves."""
        p = self.placement
        yaw = math.degrees(p.yaw)
        out = [f"plan: {self.object} at x {p.x:.3f} m, y {p.y:.3f} m, yaw {yaw:.0f} deg"]
        for f in self.faces:
            if f.ok:
                out.append(
                    f"  {f.face:>2} face: push along {OPPOSITE[f.face]}, F_tip {f.force:.1f} N, "
                    f"theta* {math.degrees(f.setup.theta_star):.1f} deg, tool tilt "
                    f"{math.degrees(f.tool_tilt):.0f} deg, eta {f.eta:.3g}"
                )
            else:
                out.append(f"  {f.face:>2} face: not pushed ({f.reason})")
        return out

    def to_json(self) -> dict:
        return {
            "placement": {"x": self.placement.x, "y": self.placement.y, "yaw": self.placement.yaw},
            "faces": [
                {
                    "face": f.face,
                    "pushed": True,
                    "tool_tilt": f.tool_tilt,
                    "f_tip": f.force,
                    "eta": f.eta,
                }
                if f.ok
                else {"face": f.face, "pushed": False, "reason": f.reason}
                for f in self.faces
            ],
        }


def plan_probe(
    base: Scenario,
    faces: tuple[str, ...] = DEFAULT_FACES,
    eta: float = DEFAULT_ETA,
    controller: str = "mpc",
    tool_cone: float = TOOL_CONE,
    placement: PlanarPose | None = None,
    safety: SafetyConfig | None = None,
) -> ProbePlan:
    """The best placement for pushing `faces` (or the one given), each face checked."""
    safety = safety or SafetyConfig()
    candidates = (
        [placement]
        if placement is not None
        else [PlanarPose(x=float(x), yaw=yaw) for yaw in PLACEMENT_YAW for x in PLACEMENT_X]
    )
    best, best_score = None, None
    for pose in candidates:
        plan = ProbePlan(
            base.object,
            pose,
            [_plan_face(base, pose, f, eta, controller, tool_cone, safety) for f in faces],
            controller,
        )
        pushed = plan.pushable
        # whole degrees: a turned copy of a symmetric object is no better than the original
        score = (len(pushed), -round(math.degrees(sum(f.tool_tilt for f in pushed))))
        if best_score is None or score > best_score:
            best, best_score = plan, score
    named = [f.setup.name for f in best.faces if f.setup is not None]
    if named:
        best.object = named[0]
    return best


def _plan_face(
    base: Scenario,
    pose: PlanarPose,
    face: str,
    eta: float,
    controller: str,
    tool_cone: float,
    safety: SafetyConfig,
) -> FacePlan:
    scenario = copy.deepcopy(base)
    scenario.object_pose = copy.deepcopy(pose)
    scenario.push_yaw = FACE_YAWS[face]  # faces are named in W, whatever the yaw
    scenario.q0 = None
    plan = FacePlan(face, scenario)
    try:
        setup = GetTippingSetup(scenario)
    except UsageError as e:
        plan.reason = str(e)
        return plan
    plan.setup = setup
    plan.reason = _face_shape(setup, pose, scenario.object)
    if plan.reason:
        return plan
    lever = float(setup.push_height - setup.pivot_point_W[2])
    u = np.asarray(setup.push_direction_W)
    face_offset = float((setup.pivot_point_W - setup.p_W_near_face) @ u)
    cap = FORCE_CAP_SHARE * safety.force_cap
    verdict = onset_verdict(
        setup.mass,
        setup.d,
        lever,
        face_offset,
        scenario.table_friction,
        scenario.fingertip_friction,
        force_limit=cap,
    )
    plan.force = verdict.f_tip
    if not verdict.feasible:
        if verdict.f_tip > cap and verdict.mode == "impossible":
            plan.reason = f"tip needs {verdict.f_tip:.0f} N, cap {cap:.0f} N"
        else:
            plan.reason = verdict.reason
        return plan
    if setup.theta_star >= safety.theta_limit:
        plan.reason = (
            f"tip needs {math.degrees(setup.theta_star):.0f} deg of tilt, the safety cap is "
            f"{math.degrees(safety.theta_limit):.0f} deg"
        )
        return plan
    try:
        q0 = PushStartConfiguration(
            scenario, standoff=scenario.start_gap, tool_cone=tool_cone, joint_margin=JOINT_MARGIN
        )
    except UsageError:
        cone = math.degrees(tool_cone)
        plan.reason = f"out of reach (push start, tool cone {cone:.0f} deg)"
        return plan
    arm, fingertip = MakeArmPlant(scenario)
    context = arm.CreateDefaultContext()
    arm.SetPositions(context, q0)
    R_WS = arm.GetFrameByName(SENSOR_FRAME).CalcPoseInWorld(context).rotation()
    p_start = setup.p_W_near_face - (FINGERTIP_RADIUS + scenario.start_gap) * u
    travel = scenario.start_gap + TravelToTilt(setup, setup.theta_star)
    # Differential IK follows the push continuously from q0 with the start orientation: the
    # whole way to theta* must stay in reach, the joint margin inside the limits (a reach
    # at both ends is not enough: the monitor's front push at x 0.5 m stalls halfway).
    q = q0
    for s in np.linspace(0.0, 1.0, PATH_SAMPLES + 1)[1:]:
        try:
            q = SolveFingertipIK(
                arm, fingertip, p_start + s * travel * u, R_WS, q, joint_margin=JOINT_MARGIN
            )
        except UsageError:
            plan.reason = (
                f"the push leaves the arm's reach {1e3 * s * travel:.0f} mm into its "
                f"{1e3 * travel:.0f} mm travel to theta*"
            )
            return plan
    plan.tool_tilt = float(PushOrientation(u).InvertAndCompose(R_WS).ToAngleAxis().angle())
    scenario.q0 = np.asarray(q0).tolist()
    verdict = check_eta(TrialConfig(scenario=scenario, eta=eta, controller=controller))
    if verdict.refused:
        plan.reason = verdict.refused
    plan.eta, plan.note = verdict.eta, verdict.note
    return plan


def _face_shape(setup: TippingSetup, pose: PlanarPose, obj: str) -> str:
    """'' for a pivot on the push line and a flat upright face at the push point, else why
    the push is left out."""
    z = float(setup.push_height)
    dz = min(FACE_DZ, 0.5 * (setup.top_height - z), 0.5 * (z - setup.pivot_point_W[2]))
    X_WO = pose_transform(pose)
    lo, hi = pivot_support(setup, X_WO, obj)
    if not lo - PIVOT_SPAN_SLACK <= 0.0 <= hi + PIVOT_SPAN_SLACK:
        return (
            f"the base would tip about a point {1e3 * min(abs(lo), abs(hi)):.0f} mm "
            "beside the push line and roll sideways"
        )
    below, _, above = face_profile(setup, X_WO, (z - dz, z, z + dz), obj)
    if below is None or above is None:
        return f"no surface within {1e3 * dz:.0f} mm of the push point"
    bend, slope = below + above, (above - below) / (2 * dz)
    if abs(bend) > FACE_CURVATURE:
        return (
            f"the face is curved where the finger pushes ({1e3 * bend:+.1f} mm off straight "
            f"over +-{1e3 * dz:.0f} mm; the tilt from the finger's travel and the slip check "
            "need a flat face)"
        )
    if abs(slope) > FACE_SLOPE:
        return f"the face leans {math.degrees(math.atan(slope)):+.0f} deg off upright"
    return ""


def truth_com(setup: TippingSetup) -> np.ndarray:
    """The model's CoM in W at rest, from one face's setup (its planar CoM and z_c)."""
    return np.array([*setup.com_xy_W, setup.pivot_point_W[2] + setup.z_c])
