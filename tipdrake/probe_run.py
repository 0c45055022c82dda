"""Running a planned probe in simulation: one closed-loop push per face, then the joint fit.

Each push is the full closed loop of `tipdrake simulate` (online estimator, MPC or constant
speed, safety monitor) on the face's scenario. The pushes are sub-critical, so the object
comes back to rest where it stood; each one starts from that rest pose in a fresh
simulation. The tilt is camera0's by default, set up per push along that push's pivot
axis on a tag facing it (the station adds one where the model has none there). A push
that topples the object ends the probe: the object is no longer where the plan put it. The
trials are logged as an unknown object's would be: no planar CoM and no truth in their
sidecars; the truth (from the model) goes in the probe set only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from tipdrake.closed_loop import TrialConfig
from tipdrake.estimation.probe_fit import ProbeEstimate, estimate_probe
from tipdrake.experiments import TrialResult, run_trial
from tipdrake.objects import standing_pose
from tipdrake.probe import Probe
from tipdrake.probe_plan import ProbePlan, truth_com
from tipdrake.station import camera_tag
from tipdrake.station.placement import pose_transform
from tipdrake.trial import Trial

WIDTH_SD = 0.0005  # m, a ruler's 1 SD on the width between two opposite edges


@dataclass
class PushRecord:
    face: str
    status: str
    reason: str
    cycle_s: float
    toppled: bool
    max_theta: float  # rad, the true maximum tilt
    tilt_rms: float  # rad, the logged tilt against the true one (what the estimator saw)
    tilt: str = "truth"  # the tilt source: "vision" (camera0's tag) or "truth"

    def to_json(self) -> dict:
        return {
            "face": self.face,
            "tilt": self.tilt,
            "status": self.status,
            "reason": self.reason,
            "cycle_s": self.cycle_s,
            "toppled": self.toppled,
            "max_theta": self.max_theta,
            "tilt_rms": self.tilt_rms,
        }


@dataclass
class ProbeRun:
    plan: ProbePlan
    pushes: list[PushRecord] = field(default_factory=list)
    probe: Probe | None = None
    estimate: ProbeEstimate | None = None
    X_WO: np.ndarray | None = None  # (4, 4) the object's model frame at rest
    com_object_truth: np.ndarray | None = None  # (3,) the model's CoM in its own frame

    @property
    def toppled(self) -> bool:
        return any(p.toppled for p in self.pushes)

    def com_object(self) -> list[float | None]:
        """The estimated CoM in the object's model frame (the SDF's), for comparing with CAD:
        a model axis along a W axis the pushes did not observe stays None (a yaw other
        than a quarter turn mixes the planar axes: both need observing)."""
        com = self.estimate.com if self.estimate is not None else [None, None, None]
        R, p = self.X_WO[:3, :3], self.X_WO[:3, 3]
        out: list[float | None] = [None, None, None]
        if com[2] is not None:
            out[2] = float(com[2] - p[2])
        for i in (0, 1):  # model axis i is column i of R
            used = [j for j in (0, 1) if abs(R[j, i]) > 1e-9]
            if all(com[j] is not None for j in used):
                out[i] = float(sum(R[j, i] * (com[j] - p[j]) for j in used))
        return out


def run_probe(
    plan: ProbePlan,
    seed: int = 0,
    width_sd: float = WIDTH_SD,
    meshcat=None,
    progress: Callable[[int, str, float, str], None] | None = None,
    tilt: str = "vision",
) -> ProbeRun:
    """Push every pushable face of the plan, then fit m and the CoM jointly.

    tilt "vision": camera0 along each push's pivot axis; a push whose tag camera0 cannot
    see (camera_tag is None) takes the truth tilt and its record says so. "truth": the
    object's pose with the tag noise model on every push.
    """
    run = ProbeRun(plan)
    pushed = plan.pushable
    trials: list[Trial] = []
    for k, face in enumerate(pushed):
        source = "vision" if tilt == "vision" and camera_tag(face.scenario) else "truth"
        config = TrialConfig(
            scenario=face.scenario,
            eta=face.eta,
            controller=plan.controller,
            tilt=source,
            seed=seed + k,
        )

        def show(t: float, phase: str, k=k, name=face.face) -> None:
            if progress is not None:
                progress(k, name, t, phase)

        result, td, simulator = run_trial(config, meshcat=meshcat, progress=show)
        run.pushes.append(_record(face.face, result, td, simulator, source))
        if result.toppled:
            return run
        trial = result.trial
        trial.meta.com_xy = None
        trial.meta.truth = None
        trial.meta.object = f"{plan.object}, face {face.face}"
        trials.append(trial)
    first = pushed[0]
    geometry, X_WO = standing_pose(
        first.scenario.object, pose_transform(plan.placement), first.scenario.table_top_z
    )
    run.X_WO = X_WO.GetAsMatrix4()
    run.com_object_truth = np.asarray(geometry.p_OCm, dtype=float)
    truth = {"mass": float(first.setup.mass), "com": truth_com(first.setup)}
    widths = plan.widths(width_sd, np.random.default_rng(seed))
    run.probe = Probe([""] * len(trials), trials, widths, plan.object, truth)
    run.estimate = estimate_probe(run.probe)
    return run


def _record(face: str, result: TrialResult, td, simulator, tilt: str) -> PushRecord:
    log = td.truth_log.FindLog(simulator.get_context())
    return PushRecord(
        face=face,
        status=result.status,
        reason=result.reason,
        cycle_s=result.cycle_s,
        toppled=result.toppled,
        max_theta=result.max_theta_true,
        tilt_rms=tilt_rms(result.trial, log.sample_times(), log.data()[0]),
        tilt=tilt,
    )


def tilt_rms(trial: Trial, t_true: np.ndarray, theta_true: np.ndarray) -> float:
    """RMS of each fresh logged tilt against the true tilt when it was measured (its row's
    time less its age): the tilt source's error as the estimator met it."""
    fresh = trial.fresh
    if not fresh.any() or len(t_true) < 2:
        return math.nan
    age = trial.tilt_age[fresh] if trial.tilt_age is not None else 0.0
    truth = np.interp(trial.t[fresh] - age, t_true, theta_true)
    return float(np.sqrt(np.mean((trial.theta[fresh] - truth) ** 2)))
