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


def plot_probe(est, probe, path: str | os.PathLike, title: str = ""):
    """A probe set from above: each tipped edge (an arrow for its push), the estimated CoM
    with its 95 % ellipse, and the truth when known."""
    fig, ax = plt.subplots(figsize=(6, 5.5))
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
        theta = est.trials[k]["theta_star"]
        label = f"trial {k}" + ("" if theta is None else f": θ* {np.rad2deg(theta):.1f}°")
        ax.text(p[0] * 1e3, p[1] * 1e3, label, fontsize=8)
    if est.ok and est.com[0] is not None and est.com[1] is not None:
        cx, cy = est.com[0], est.com[1]
        cov = est.cov[1:3, 1:3]
        vals, vecs = np.linalg.eigh(cov)
        t = np.linspace(0, 2 * np.pi, 100)
        # 95 % of a 2-D normal lies inside sqrt(chi2(2, 0.95)) = 2.448 SDs.
        ring = vecs @ (2.448 * np.sqrt(np.maximum(vals, 0))[:, None] * [np.cos(t), np.sin(t)])
        ax.plot((cx + ring[0]) * 1e3, (cy + ring[1]) * 1e3, color="black", lw=1)
        ax.plot(cx * 1e3, cy * 1e3, "k+", ms=10, label="estimated CoM (95 % ellipse)")
    if probe.truth is not None:
        tx, ty = probe.truth["com"][:2]
        ax.plot(tx * 1e3, ty * 1e3, "x", color="tab:green", ms=8, label="truth")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (mm, W)")
    ax.set_ylabel("y (mm, W)")
    heading = title or "probe"
    if est.ok:
        heading += f": m {est.mass:.3f} kg" + (
            "" if est.com[2] is None else f", CoM z {1e3 * est.com[2]:.1f} mm"
        )
    ax.set_title(heading)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)
