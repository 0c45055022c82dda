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


def _fit_label(est: Estimate, name: str, r) -> str:
    """A fit's legend entry: m and z_c, or without com_xy the moments m d and m z_c."""
    theta = f"θ*={np.rad2deg(r.theta_star):.2f}°"
    if est.moments_only and name != "truth":
        m = est.moments(r)
        return f"{name}: m·d={m['m_d']:.4f} kg m, m·z_c={m['m_z_c']:.4f} kg m², {theta}"
    return f"{name}: m={r.mass:.3f} kg, z_c={100 * r.z_c:.2f} cm, {theta}"
