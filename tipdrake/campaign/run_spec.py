"""One campaign trial in Drake: the spec's object written as an SDF, the checks `simulate`
makes before motion, the closed-loop trial, and one flat results row.

The trial is what `tipdrake simulate` runs, with the truth tilt source and the sensor noise
model (rendering the tag would cost more than the rest of the trial; the vision path has its
own tests and benchmarks). A SLIDE fault lowers the plant's table friction only: the check
before motion sees the friction the operator believes, as on a real table.
"""

from __future__ import annotations

import copy
import math
import time
import traceback
from pathlib import Path

import numpy as np

from tipdrake.campaign.objects import object_sdf
from tipdrake.campaign.plan import HOLD_S, START_GAP_M, TrialSpec
from tipdrake.control.safety_rules import FaultCode
from tipdrake.faults import FaultKind
from tipdrake.files import write_text_atomic
from tipdrake.mechanics import STANDARD_GRAVITY

ACCURATE = 0.05  # relative error below which an accepted estimate counts as right


def reason_code(stage: str, reason: str, safety_code: str = "") -> str:
    """A short category of why a trial did not end ok, for tallies."""
    if not reason:
        return ""
    if stage == "error":
        return "error"
    if reason == "the object toppled":
        return "toppled"
    if stage == "before_motion":
        if "slide" in reason:
            return "before motion: would slide"
        if "reach" in reason or "IK" in reason or "inverse kinematics" in reason:
            return "before motion: out of reach"
        return "before motion: " + reason.split(":")[0].split("(")[0].strip()[:40]
    if safety_code:
        return f"safety: {safety_code.lower()}"
    if reason.startswith("the trial did not finish"):
        return "did not finish"
    return "estimate: " + reason.split(":")[0].split("(")[0].strip()[:40]


# The estimate's warning that names a fault the trial survived (tipdrake.estimation.anomalies)
FAULT_WARNINGS = {
    FaultKind.FT_SPIKE.value: "force_spikes",
    FaultKind.TAG_DROPOUT.value: "tilt_gap",
    FaultKind.CAMERA_STALL.value: "tilt_gap",
}


def fault_outcome(row: dict) -> str:
    """How an injected fault ended: stopped (a refusal), reported (accepted, with the
    estimate's warning naming it), harmless (accepted within ACCURATE, no warning),
    undetected (accepted, off by more, no warning), toppled, or not reached (refused before
    motion, or timed after the push had ended)."""
    if row["fault"] == "none":
        return ""
    if row["toppled"]:
        return "toppled"
    if row["stage"] in ("before_motion", "error") or not row["fault_reached"]:
        return "not reached"
    if row["status"] == "ok":
        named = FAULT_WARNINGS.get(row["fault"])
        if named is not None and named in row["warnings"].split(","):
            return "reported"
        worst = max(abs(row["mass_err"]), abs(row["z_c_err"]))
        return "harmless" if worst < ACCURATE else "undetected"
    return "stopped"


def _sliding_friction(verdict, mu_finger: float, fraction: float) -> float:
    """fraction x the table friction at which sliding starts with tipping, from the check
    before motion (check_feasibility's verdict is for a unit mass)."""
    needed = verdict.f_tip / (STANDARD_GRAVITY + verdict.f_tip * mu_finger)
    return round(fraction * needed, 4)


def _fault_reached(spec: TrialSpec, td, context) -> bool:
    """Whether the trial met its fault: SLIDE is there from the start; the others only if the
    push lasted until their onset."""
    if spec.fault.kind == FaultKind.SLIDE:
        return True
    for name in ("fault_wrench", "fault_tilt", "fault_link"):
        if td.diagram.HasSubsystemNamed(name):
            system = td.diagram.GetSubsystemByName(name)
            return bool(system.reached(system.GetMyContextFromRoot(context)))
    raise RuntimeError(f"the trial diagram has no system for fault {spec.fault.kind.value}")


def run_spec(spec: TrialSpec, objects_dir: Path) -> dict:
    """The results row of one trial (never raises: an exception is a row with stage
    "error" and its message)."""
    row = spec.params()
    row.update(
        stage="", status="", reason="", reason_code="", toppled=False, eta_applied=math.nan,
        mass_true=math.nan, z_c_true=math.nan, d_true=math.nan, theta_star_true=math.nan,
        mass_est=math.nan, z_c_est=math.nan, theta_star_est=math.nan,
        mass_err=math.nan, z_c_err=math.nan, theta_star_err=math.nan,
        mass_covered=False, z_c_covered=False,
        max_theta_deg=math.nan, margin_deg=math.nan, table_friction_true=spec.table_friction,
        cycle_s=math.nan, sim_s=math.nan, wall_s=math.nan, safety_code="",
        fault_reached=False, warnings="",
    )  # fmt: skip
    start = time.perf_counter()
    try:
        _run(spec, objects_dir, row)
    except Exception as e:  # noqa: BLE001 - one trial's failure must not end the campaign
        last = traceback.extract_tb(e.__traceback__)[-1]
        row.update(
            stage="error",
            status="error",
            reason=f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''} "
            f"({Path(last.filename).name}:{last.lineno})",
        )
    row["wall_s"] = time.perf_counter() - start
    row["reason_code"] = reason_code(row["stage"], row["reason"], row["safety_code"])
    row["fault_outcome"] = fault_outcome(row)
    return row


def prepare_trial(spec: TrialSpec, objects_dir: Path, row: dict):
    """The spec's TrialConfig with everything decided before motion (the push-start pose,
    the checks, eta as applied, the fault), or None with the refusal written into `row`."""
    # Drake is imported here, in the worker, so the command's input checks stay fast
    from tipdrake.closed_loop import TrialConfig, check_eta, check_feasibility
    from tipdrake.errors import UsageError
    from tipdrake.station import GetTippingSetup, LoadScenario, ResolveScenario

    if spec.object is not None:
        path = objects_dir / f"{spec.object.name}.sdf"
        if not path.is_file():  # a Ray worker on another machine: write its own copy
            write_text_atomic(path, object_sdf(spec.object))
        scenario = LoadScenario()
        scenario.object = str(path)
    else:
        from tipdrake.objects import models_dir

        scenario = LoadScenario(str(models_dir() / "scenarios" / f"{spec.catalogue}.yaml"))
    scenario.table_friction = spec.table_friction
    scenario.fingertip_mesh_resolution = spec.fingertip_mesh_m
    scenario.fingertip_friction = spec.fingertip_friction
    scenario.start_gap = START_GAP_M
    row["stage"] = "before_motion"
    try:
        # Resolved once (the push-start IK), so the checks and the trial do not redo it
        scenario = ResolveScenario(scenario)
        setup = GetTippingSetup(scenario)
    except (UsageError, RuntimeError) as e:
        row.update(status="refused", reason=str(e).splitlines()[0])
        return None
    config = TrialConfig(
        scenario=scenario,
        eta=spec.eta,
        controller=spec.controller,
        tilt="truth",
        seed=spec.seed,
        hold_s=HOLD_S,
    )
    row.update(
        mass_true=setup.mass,
        z_c_true=setup.z_c,
        d_true=setup.d,
        theta_star_true=math.degrees(setup.theta_star),
    )
    verdict = check_feasibility(config)
    if not verdict.feasible:
        row.update(status="refused", reason=verdict.reason)
        return None
    eta = check_eta(config)
    if eta.refused:
        row.update(status="refused", reason=eta.refused)
        return None
    config.eta = eta.eta  # raised to the watchdog's guaranteed floor where it was below it
    if spec.fault is not None and spec.fault.kind == FaultKind.SLIDE:
        actual = copy.deepcopy(scenario)
        actual.table_friction = _sliding_friction(
            verdict, scenario.fingertip_friction, spec.slide_fraction
        )
        row["table_friction_true"] = actual.table_friction
        config.scenario = actual
    elif spec.fault is not None:
        config.fault = spec.fault
    return config


def _run(spec: TrialSpec, objects_dir: Path, row: dict) -> None:
    from tipdrake.experiments import run_trial

    config = prepare_trial(spec, objects_dir, row)
    if config is None:
        return
    row["stage"] = "run"
    result, td, simulator = run_trial(config)
    context = simulator.get_context()
    est = td.estimator.estimator(td.estimator.GetMyContextFromRoot(context))
    code = td.safety.GetOutputPort("fault_code").Eval(td.safety.GetMyContextFromRoot(context))
    safety = FaultCode(int(np.asarray(code).ravel()[0]))
    if spec.fault is not None:
        row["fault_reached"] = _fault_reached(spec, td, context)
    row.update(
        status=result.status,
        reason=result.reason,
        toppled=result.toppled,
        eta_applied=float(est.eta_applied),
        max_theta_deg=math.degrees(result.max_theta_true),
        margin_deg=math.degrees(result.theta_star_true - result.max_theta_true),
        cycle_s=result.cycle_s,
        sim_s=result.sim_s,
        safety_code=safety.name if safety != FaultCode.NONE else "",
    )
    row["warnings"] = ",".join(w.code for w in result.offline.warnings)
    if result.offline.ok:
        c = result.offline.combined
        row.update(mass_est=c.mass, z_c_est=c.z_c, theta_star_est=math.degrees(c.theta_star))
        if c.mass is not None and c.z_c is not None:
            row.update(
                mass_err=c.mass / row["mass_true"] - 1.0,
                z_c_err=c.z_c / row["z_c_true"] - 1.0,
                theta_star_err=math.degrees(c.theta_star) / row["theta_star_true"] - 1.0,
                mass_covered=bool(c.mass_ci95[0] <= row["mass_true"] <= c.mass_ci95[1]),
                z_c_covered=bool(c.z_c_ci95[0] <= row["z_c_true"] <= c.z_c_ci95[1]),
            )
