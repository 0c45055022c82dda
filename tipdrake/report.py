"""Plain-text tables of an estimate for the terminal (shared by estimate and simulate)."""

from __future__ import annotations

import numpy as np

from tipdrake.estimation.estimate import Estimate


def _ci(lo_hi, scale=1.0, fmt="{:.4f}") -> str:
    lo, hi = lo_hi
    return "[" + fmt.format(lo * scale) + ", " + fmt.format(hi * scale) + "]"


def estimate_table(est: Estimate, label: str = "") -> str:
    """Push, retract and combined (with 95 % CI), truth and relative error when known."""
    lines = []
    if label:
        lines.append(label)
    if not est.ok:
        lines.append(f"status: REFUSED — {est.reason}")
        _notes(est, lines)
        return "\n".join(lines)
    if est.moments_only:
        return _moments_table(est, lines)
    head = f"{'':<10} {'mass (kg)':<26} {'z_c (cm)':<26} {'theta* (deg)':<24}"
    lines.append(head)
    for name in ("push", "retract", "combined"):
        r = getattr(est, name)
        m, z, t = f"{r.mass:.4f}", f"{100 * r.z_c:.3f}", f"{np.rad2deg(r.theta_star):.3f}"
        if name == "combined":
            m += " " + _ci(r.mass_ci95)
            z += " " + _ci(r.z_c_ci95, 100, "{:.3f}")
            t += " " + _ci(r.theta_star_ci95, 180 / np.pi, "{:.2f}")
        lines.append(f"{name:<10} {m:<26} {z:<26} {t:<24}")
    if est.truth is not None:
        tr = est.truth
        lines.append(
            f"{'truth':<10} {tr['mass']:<26.4f} {100 * tr['z_c']:<26.3f} "
            f"{np.rad2deg(tr['theta_star']):<24.3f}"
        )
        rel = est.rel_error()
        cells = [f"{100 * rel[k]:+.2f} %" for k in ("mass", "z_c", "theta_star")]
        lines.append(f"{'rel. error':<10} {cells[0]:<26} {cells[1]:<26} {cells[2]:<24}")
    tail = f"F_max {est.f_max:.3f} N"
    if np.isfinite(est.f_safe):
        tail += f"   F_safe {est.f_safe:.3f} N (eta {est.eta:g})"
    tail += (
        f"   max tilt {np.rad2deg(est.max_theta):.2f} deg   tilt from "
        f"{est.series.get('tilt_source', '?')}   friction lever "
        f"{1e3 * est.combined.friction_arm:.1f} mm   fit {est.fit_ms:.1f} ms"
    )
    lines.append(tail)
    _notes(est, lines)
    return "\n".join(lines)


def _notes(est: Estimate, lines: list[str]) -> None:
    """The estimate's warnings, then its notes: a warning is about the rig, a note about
    how the estimate was made."""
    lines.extend(f"warning: {w.message}" for w in est.warnings)
    lines.extend(f"note: {n}" for n in est.notes)


def _moments_table(est: Estimate, lines: list[str]) -> str:
    """Without com_xy: the moments m d and m z_c and theta*, by phase."""
    lines.append(f"{'':<10} {'m d (kg m)':<26} {'m z_c (kg m^2)':<26} {'theta* (deg)':<24}")
    for name in ("push", "retract", "combined"):
        r = getattr(est, name)
        m = est.moments(r)
        md, mz = f"{m['m_d']:.5f}", f"{m['m_z_c']:.5f}"
        t = f"{np.rad2deg(r.theta_star):.3f}"
        if name == "combined":
            md += " " + _ci(m["m_d_ci95"], 1.0, "{:.5f}")
            mz += " " + _ci(m["m_z_c_ci95"], 1.0, "{:.5f}")
            t += " " + _ci(r.theta_star_ci95, 180 / np.pi, "{:.2f}")
        lines.append(f"{name:<10} {md:<26} {mz:<26} {t:<24}")
    lines.append(f"F_max {est.f_max:.3f} N   max tilt {np.rad2deg(est.max_theta):.2f} deg")
    _notes(est, lines)
    return "\n".join(lines)


def probe_table(est, label: str = "") -> str:
    """A probe set's joint estimate: m and the CoM with 95 % CI, each edge's theta*, the
    truth and the errors when known, the consistency warnings."""
    lines = [label] if label else []
    for k, t in enumerate(est.trials):
        theta = (
            "refused"
            if t["theta_star"] is None
            else (
                f"theta* {np.rad2deg(t['theta_star']):.2f} deg "
                + _ci(t["theta_star_ci95"], 180 / np.pi, "{:.2f}")
            )
        )
        point = ", ".join(f"{v:.4f}" for v in t["edge"]["point"])
        lines.append(f"trial {k}: edge through ({point}) m, {theta}")
    if not est.ok:
        lines.append(f"status: REFUSED — {est.reason}")
        lines.extend(f"note: {n}" for n in est.notes)
        return "\n".join(lines)
    lines.append(f"mass  {est.mass:.4f} kg {_ci(est.mass_ci95)}")
    for name, c, ci in zip("xyz", est.com, est.com_ci95, strict=True):
        value = "not observed" if c is None else f"{1e3 * c:.2f} mm {_ci(ci, 1e3, '{:.2f}')}"
        lines.append(f"com {name} {value}")
    errors = est.errors()
    if errors is not None:
        com = "  ".join(
            f"{name} {'-' if e is None else f'{1e3 * e:+.2f} mm'}"
            for name, e in zip("xyz", errors["com"], strict=True)
        )
        lines.append(f"error: mass {100 * errors['mass']:+.2f} %   com {com}")
    lines.extend(f"warning: {w['message']}" for w in est.warnings)
    lines.extend(f"note: {n}" for n in est.notes)
    return "\n".join(lines)


def simulate_table(result, config) -> str:
    """`tipdrake simulate`'s summary: online and offline estimates, truth, the cycle."""
    lines = [
        f"{result.trial.meta.object}: eta {config.eta:g}, controller {config.controller}, "
        f"tilt {config.tilt}, seed {config.seed}",
        f"status: {result.status.upper()}" + (f" — {result.reason}" if result.reason else ""),
    ]
    if result.online is not None:
        lines += ["", estimate_table(result.online, "online estimate (in the loop):")]
    lines += ["", estimate_table(result.offline, "offline refit of the recorded log:")]
    lines += [
        "",
        f"cycle {result.cycle_s:.1f} s   max tilt {np.rad2deg(result.max_theta_true):.2f} deg "
        f"(theta* {np.rad2deg(result.theta_star_true):.2f} deg, toppled: "
        f"{'YES' if result.toppled else 'no'})   simulated {result.sim_s:.1f} s in "
        f"{result.wall_s:.1f} s (real-time factor {result.real_time_factor:.2f})",
    ]
    if result.fault:
        lines.append(f"safety: {result.fault}")
    return "\n".join(lines)
