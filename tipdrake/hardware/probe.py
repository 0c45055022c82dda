"""A probe on the real arm (`tipdrake run --probe`): the pushes of a probe plan one after
another, each a `tipdrake run` trial, then the joint fit of m and the 3-D CoM.

Why it is shaped like this:
- The plan is the simulation's (tipdrake.probe_plan: placement, faces, reach with a tilting
  tool, the force cap, tipping before sliding, eta), made from the scenario's object model
  before anything moves. On an unknown object its forces and theta* come from the model's
  `<inertial>`, a guess: the online estimator, the theta* watchdog and the safety monitor act
  on the measured data, as in every run.
- tipdrake never moves the arm from one face to the next: that way passes around the object,
  and the robot's own motion (RAPID MoveAbsJ to the printed joint target, or the pendant)
  plans it inside the controller's safety zones. The operator confirms each face, with the
  object at the plan's placement and the arm at that face's start; each push then runs the
  ready check of `tipdrake run`, which refuses before any motion when the arm is not within
  q0_tolerance of that start.
- A dry run checks the links and the first face's start: the later faces' starts are where
  the operator will move the arm, so they are printed, not checked.
- A declined face, a refused check or a fault ends the probe there, stopped and reported;
  the trials already made are kept, and the joint fit runs once every push is in.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tipdrake.estimation.probe_fit import ProbeEstimate, estimate_probe
from tipdrake.hardware.run import HardwareRunResult, run_hardware
from tipdrake.probe import Probe
from tipdrake.probe_plan import FacePlan, ProbePlan, plan_probe
from tipdrake.station import Scenario
from tipdrake.trial import Trial

Confirm = Callable[[str], bool]


def rapid_jointtarget(q: list[float] | np.ndarray) -> str:
    """A face's start joints as a RAPID jointtarget literal (deg, no external axes), for the
    robot program's MoveAbsJ."""
    joints = ",".join(f"{math.degrees(v):.2f}" for v in q)
    return f"[[{joints}],[9E9,9E9,9E9,9E9,9E9,9E9]]"


def plan_hardware_probe(scenario: Scenario, faces: tuple[str, ...], tool_cone: float) -> ProbePlan:
    """The probe plan for the rig's object, at the placement the plan chooses (where the
    operator puts the object: the scenario's own object_pose is the single-push setup's,
    often out of reach of the side pushes)."""
    hw = scenario.hardware
    return plan_probe(scenario, faces, hw.eta, hw.controller, tool_cone, safety=hw.safety)


def face_instructions(plan: ProbePlan, face: FacePlan) -> str:
    """What the operator must have done before this face's push, in one line."""
    p = plan.placement
    axis = face.setup.pivot_axis_W
    return (
        f"{face.face} face: object at x {p.x:.3f} m, y {p.y:.3f} m, yaw "
        f"{math.degrees(p.yaw):.0f} deg; arm at MoveAbsJ {rapid_jointtarget(face.scenario.q0)}; "
        f"tilt about the pivot axis ({axis[0]:+.2f}, {axis[1]:+.2f}, {axis[2]:+.2f}) in W"
    )


@dataclass
class HardwareProbeResult:
    status: str  # "ok" or "refused"
    reason: str
    dry_run: bool
    plan: ProbePlan
    pushes: list[tuple[str, HardwareRunResult]] = field(default_factory=list)
    probe: Probe | None = None
    estimate: ProbeEstimate | None = None

    def to_json(self) -> dict:
        out = self.estimate.to_json() if self.estimate is not None else {"status": self.status}
        if self.status != "ok":
            out["status"], out["reason"] = "refused", self.reason
        out["dry_run"] = self.dry_run
        out["plan"] = self.plan.to_json()
        out["pushes"] = [{"face": face, **result.to_json()} for face, result in self.pushes]
        return out


def run_hardware_probe(
    plan: ProbePlan,
    confirm: Confirm,
    *,
    dry_run: bool = False,
    width_sd: float = 0.0005,
    run: Callable[..., HardwareRunResult] = run_hardware,
    progress: Callable[[float, str], None] | None = None,
    on_start: Callable[[], None] | None = None,
    on_trial: Callable[[int, Trial], None] | None = None,
) -> HardwareProbeResult:
    """Push every pushable face of `plan` on the rig, each after the operator's `confirm`
    (given the face's name; face_instructions says what it needs), then fit them jointly.
    `run` is the one-trial runner (run_hardware); `on_start` is called once, before the
    first motion, and `on_trial` with each push's log as soon as it is in (so a later fault
    loses none)."""
    result = HardwareProbeResult("ok", "", dry_run, plan)
    refusal = plan.refusal()
    if refusal:
        result.status, result.reason = "refused", f"not attempted: {refusal}"
        return result
    trials: list[Trial] = []
    started = False

    def first_motion() -> None:
        nonlocal started
        if not started and on_start is not None:
            on_start()
        started = True

    for face in plan.pushable:
        if not confirm(face.face):
            result.status = "refused"
            result.reason = f"stopped by the operator at the {face.face} face"
            return result
        scenario = copy.deepcopy(face.scenario)
        scenario.hardware.eta, scenario.hardware.controller = face.eta, plan.controller
        pushed = run(scenario, dry_run=dry_run, progress=progress, on_start=first_motion)
        result.pushes.append((face.face, pushed))
        if pushed.status != "ok":
            result.status, result.reason = "refused", f"{face.face} face: {pushed.reason}"
            return result
        if dry_run:
            return result  # the later faces' starts are the operator's to reach: not checked
        trial = pushed.trial
        trial.meta.com_xy = None
        trial.meta.truth = None
        trial.meta.object = f"{plan.object}, face {face.face}"
        if on_trial is not None:
            on_trial(len(trials), trial)
        trials.append(trial)
    result.probe = Probe([""] * len(trials), trials, plan.widths(width_sd), plan.object, None)
    result.estimate = estimate_probe(result.probe)
    if not result.estimate.ok:
        result.status, result.reason = "refused", result.estimate.reason
    return result
