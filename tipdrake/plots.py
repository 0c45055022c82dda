"""Figures: the torque-angle fit (paper Fig. "model fit") and the live force/angle data.

matplotlib with the Agg backend, so plots are written headless; files are written to a
temporary name and renamed, so a failed plot never leaves a half-written PNG.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tipdrake.estimation.estimate import Estimate  # noqa: E402
from tipdrake.files import atomic_output  # noqa: E402
from tipdrake.mechanics import restoring_torque  # noqa: E402

PHASE_COLORS = {"push": "tab:red", "retract": "tab:blue", "combined": "black", "truth": "tab:green"}


def save_figure(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=120)
    finally:
        plt.close(fig)
    return path


def plot_fit(est: Estimate, path: str | os.PathLike, title: str = "", gravity: float = 9.80665):
    """Torque about the pivot vs tilt, by phase, with the fitted models extrapolated to
    theta* (and the truth when known); beside it, force and tilt against time."""
    s = est.series
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(12, 4.6))
    if not s:
        ax.text(0.5, 0.5, f"refused: {est.reason}", ha="center", va="center", wrap=True)
        ax.set_axis_off()
        ax_t.set_axis_off()
        return save_figure(fig, path)
    theta_deg = np.rad2deg(s["theta"])
    for name in ("push", "retract"):
        a, b = s[name]
        ax.plot(
            theta_deg[a:b],
            s["tau"][a:b],
            ".",
            ms=3,
            alpha=0.5,
            color=PHASE_COLORS[name],
            label=f"{name} data",
        )
    fits = [(n, getattr(est, n)) for n in ("push", "retract", "combined")]
    if est.truth is not None and not est.moments_only:
        from types import SimpleNamespace

        d = est.combined.d if est.combined else (est.push.d if est.push else None)
        if d is not None:
            fits.append(
                (
                    "truth",
                    SimpleNamespace(
                        mass=est.truth["mass"],
                        z_c=est.truth["z_c"],
                        theta_star=est.truth["theta_star"],
                        d=d,
                    ),
                )
            )
    for name, r in fits:
        if r is None:
            continue
        th = np.linspace(0.0, r.theta_star, 200)
        ls = "--" if name == "truth" else "-"
        ax.plot(
            np.rad2deg(th),
            restoring_torque(th, r.mass, r.z_c, r.d, gravity),
            ls,
            color=PHASE_COLORS[name],
            lw=1.6 if name == "combined" else 1.0,
            label=_fit_label(est, name, r),
        )
    if est.combined is not None:
        lo, hi = np.rad2deg(est.combined.theta_star_ci95)
        ax.axvspan(lo, hi, color="0.85", zorder=0, label="θ* 95 % CI")
    if np.isfinite(est.lift_off_tilt):
        cut = np.rad2deg(est.lift_off_tilt)
        ax.axvline(cut, color="0.4", ls=":", lw=1, label=f"fitted from {cut:.2f}° (lift-off)")
    lines = warning_lines(est)
    if lines:
        ax.text(
            0.02,
            0.02,
            "\n".join(lines),
            transform=ax.transAxes,
            fontsize=7,
            va="bottom",
            color="tab:red",
            bbox={"facecolor": "white", "edgecolor": "tab:red", "alpha": 0.85},
        )
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("tilt θ (deg)")
    ax.set_ylabel("torque about the pivot (N m)")
    ax.set_title(title or "torque-angle fit")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)

    t = s["t"] - s["t"][0]
    ax_t.plot(t, s["force"], color="tab:purple", lw=1, label="|F| (N)")
    if np.isfinite(est.f_safe):
        ax_t.axhline(est.f_safe, color="tab:purple", ls=":", lw=1, label="F_safe")
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("force (N)", color="tab:purple")
    ax2 = ax_t.twinx()
    tilt_label = f"θ ({s['tilt_source']}"
    if np.isfinite(est.tilt_latency_s):
        tilt_label += f", tag latency {1e3 * est.tilt_latency_s:.0f} ms"
    if np.isfinite(est.tilt_scale):
        tilt_label += f", tag scale {est.tilt_scale:.3f}"
    if np.isfinite(est.arm_yield):
        tilt_label += f", arm yield {1e3 * est.arm_yield:.2f} mm/N"
    ax2.plot(t, theta_deg, color="tab:orange", lw=1, label=tilt_label + ")")
    ax2.legend(fontsize=7, loc="lower right")
    ax2.set_ylabel("tilt θ (deg)", color="tab:orange")
    for name in ("push", "retract"):
        a, b = s[name]
        ax_t.axvspan(t[a], t[b - 1], color=PHASE_COLORS[name], alpha=0.07)
    ax_t.set_title("force and tilt (shaded: fitted push / retract)")
    ax_t.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def warning_lines(est: Estimate, width: int = 80) -> list[str]:
    """The estimate's warnings as the fit plot shows them: the code and the message's first
    clause (up to its colon), cut to `width` characters."""
    lines = []
    for w in est.warnings:
        text = f"warning {w.code}: {w.message.split(':')[0]}"
        lines.append(text if len(text) <= width else text[: width - 1] + "…")
    return lines


def _fit_label(est: Estimate, name: str, r) -> str:
    """A fit's legend entry: m and z_c, or without com_xy the moments m d and m z_c."""
    theta = f"θ*={np.rad2deg(r.theta_star):.2f}°"
    if est.moments_only and name != "truth":
        m = est.moments(r)
        return f"{name}: m·d={m['m_d']:.4f} kg m, m·z_c={m['m_z_c']:.4f} kg m², {theta}"
    return f"{name}: m={r.mass:.3f} kg, z_c={100 * r.z_c:.2f} cm, {theta}"


def plot_probe(est, probe, path: str | os.PathLike, title: str = "") -> Path:
    """Write probe_figure(est, probe, title) to path (PNG)."""
    return save_figure(probe_figure(est, probe, title), path)


def probe_figure(est, probe, title: str = ""):
    """A probe set in three parts: from above, each tipped edge (an arrow for its push), the
    estimated CoM with its 95 % ellipse and the truth; from the side, in the plane of the
    first push, the CoM's height with its ellipse and each push's own z_c, and a line from
    each edge in that plane to the CoM (its angle from vertical is the edge's theta*); and a
    table of every edge's toppling angle. The stability profile reads at a glance."""
    fig = plt.figure(figsize=(11, 7.5))
    grid = fig.add_gridspec(2, 2, height_ratios=[3, 1])
    top, side = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    _probe_top_view(top, est, probe)
    _probe_side_view(side, est, probe)
    _probe_table(fig.add_subplot(grid[1, :]), est, probe)
    heading = title or "probe"
    if est.ok:
        heading += f": m {est.mass:.3f} kg" + (
            "" if est.com[2] is None else f", CoM z {1e3 * est.com[2]:.1f} mm"
        )
    else:
        heading += f": {est.status} ({est.reason})"
    fig.suptitle(heading)
    fig.tight_layout()
    return fig


def _ellipse(center: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """(2, 100) points of the 95 % ellipse of a 2-D normal: sqrt(chi2(2, 0.95)) = 2.448 SDs."""
    vals, vecs = np.linalg.eigh(cov)
    t = np.linspace(0, 2 * np.pi, 100)
    ring = vecs @ (2.448 * np.sqrt(np.maximum(vals, 0))[:, None] * [np.cos(t), np.sin(t)])
    return np.asarray(center)[:, None] + ring


def _probe_top_view(ax, est, probe) -> None:
    for k, trial in enumerate(probe.trials):
        g = trial.meta.geometry()
        p, a, u = g.pivot_point, g.axis, g.push_direction
        ends = np.array([p - 0.05 * a, p + 0.05 * a])
        ax.plot(ends[:, 0] * 1e3, ends[:, 1] * 1e3, color="tab:red", lw=2)
        ax.annotate(
            "",
            xy=(p[0] * 1e3, p[1] * 1e3),
            xytext=((p[0] - 0.04 * u[0]) * 1e3, (p[1] - 0.04 * u[1]) * 1e3),
            arrowprops={"arrowstyle": "->", "color": "0.4"},
        )
        ax.text(p[0] * 1e3, p[1] * 1e3, f"edge {k}", fontsize=8)
    if est.ok and est.com[0] is not None and est.com[1] is not None:
        ring = _ellipse(np.array(est.com[:2]), est.cov[1:3, 1:3])
        ax.plot(ring[0] * 1e3, ring[1] * 1e3, color="black", lw=1)
        ax.plot(est.com[0] * 1e3, est.com[1] * 1e3, "k+", ms=10, label="CoM (95 % ellipse)")
    if probe.truth is not None:
        tx, ty = probe.truth["com"][:2]
        ax.plot(tx * 1e3, ty * 1e3, "x", color="tab:green", ms=8, label="truth")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm, W)")
    ax.set_ylabel("y (mm, W)")
    ax.set_title("from above: the tipped edges", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _probe_side_view(ax, est, probe) -> None:
    """The plane of the first push: the W axis it runs along, against height."""
    u0 = probe.trials[0].meta.geometry().push_direction
    i = int(np.argmax(np.abs(u0[:2])))
    name = "xy"[i]
    if est.ok and est.com[2] is not None:
        c = est.com[i]
        for k, trial in enumerate(probe.trials):
            g = trial.meta.geometry()
            if abs(g.push_direction[i]) < 0.99 or c is None:
                continue  # an edge across this plane
            ax.plot(g.pivot_point[i] * 1e3, 0.0, "^", color="tab:red", ms=9)
            ax.plot([g.pivot_point[i] * 1e3, c * 1e3], [0.0, est.com[2] * 1e3], color="0.6", lw=1)
            ax.text(g.pivot_point[i] * 1e3, -6.0, f"edge {k}", fontsize=8, ha="center", va="top")
        per_push = est.consistency.get("per_push", [])
        for row in per_push:
            z, se = row["com_z"], row["se"]
            x = c if c is not None else 0.0
            ax.errorbar(
                x * 1e3,
                z * 1e3,
                yerr=1.96 * se * 1e3,
                fmt=".",
                color="tab:blue",
                alpha=0.5,
                capsize=3,
            )
        if per_push:
            ax.plot([], [], ".", color="tab:blue", label="each push's z_c (95 %)")
        if c is not None:
            ring = _ellipse(np.array([c, est.com[2]]), est.cov[np.ix_([1 + i, 3], [1 + i, 3])])
            ax.plot(ring[0] * 1e3, ring[1] * 1e3, color="black", lw=1)
            lo, hi = est.com_ci95[2]
            label = f"CoM (95 % ellipse; z {1e3 * lo:.1f} to {1e3 * hi:.1f} mm)"
            ax.plot(c * 1e3, est.com[2] * 1e3, "k+", ms=10, label=label)
    if probe.truth is not None:
        t = probe.truth["com"]
        ax.plot(t[i] * 1e3, t[2] * 1e3, "x", color="tab:green", ms=8, label="truth")
    ax.axhline(0.0, color="0.3", lw=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{name} (mm, W)")
    ax.set_ylabel("z above the table (mm)")
    ax.set_title(f"from the side, along {name}: the CoM height", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _probe_table(ax, est, probe) -> None:
    ax.axis("off")
    rows = []
    for k, trial in enumerate(probe.trials):
        g = trial.meta.geometry()
        info = est.trials[k] if k < len(est.trials) else {}
        theta, ci = info.get("theta_star"), info.get("theta_star_ci95")
        rows.append(
            [
                f"edge {k}",
                f"({1e3 * g.pivot_point[0]:.1f}, {1e3 * g.pivot_point[1]:.1f}) mm",
                f"({g.push_direction[0]:+.2f}, {g.push_direction[1]:+.2f})",
                "-" if theta is None else f"{np.rad2deg(theta):.2f}°",
                "-" if ci is None else f"{np.rad2deg(ci[0]):.2f} … {np.rad2deg(ci[1]):.2f}°",
                info.get("status", "-"),
            ]
        )
    columns = ["edge", "pivot point (W)", "push direction", "θ*", "θ* 95 % CI", "status"]
    table = ax.table(cellText=rows, colLabels=columns, loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.3)
