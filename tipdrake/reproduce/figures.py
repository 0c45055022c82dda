"""The reproduction's figures, drawn from results.csv and the saved trial logs.

fig_live.png          raw force, tilt and pivot torque against time (paper Fig. 6)
fig_fit.png           torque-angle fit, push/retract separated (tipdrake.plots.plot_fit)
fig_error_abs.png     absolute error vs eta, box plots over objects (paper Fig. 8)
fig_error_rel.png     relative error vs eta, per object (paper Fig. 9)
fig_cycle_vs_mass.png cycle time vs mass, sim controllers and the paper's Table III

The representative trial is the box at eta = 0.1 (MPC, seed 0), as in the paper, read back
from its log so the figures need nothing but the sweep's output directory.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tipdrake import paper
from tipdrake.plots import PHASE_COLORS, plot_fit, plt, save_figure
from tipdrake.reproduce.report import DISPLAY, abs_error, group_rows, rel_error
from tipdrake.reproduce.results import Row, param_column

MARKERS = {"box": "s", "heart": "v", "flashlight": "D", "monitor": "o"}
OBJECT_COLORS = {"box": "tab:blue", "heart": "tab:red", "flashlight": "tab:olive", "monitor": "0.2"}
ETA_COLORS = {0.1: "tab:red", 0.5: "tab:orange", 0.65: "tab:blue"}


def plot_live(trial, path: str | Path, title: str = "") -> Path:
    """Force (along the push and magnitude), tilt and torque about the pivot vs time, the
    phases shaded: the paper's "live raw data" figure, from the recorded log itself."""
    from tipdrake.mechanics import pivot_torque

    geometry = trial.meta.geometry()
    t = trial.t - trial.t[0]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    f_push = trial.force @ geometry.push_direction
    axes[0].plot(t, np.linalg.norm(trial.force, axis=1), lw=0.8, color="tab:purple", label="|F|")
    axes[0].plot(t, f_push, lw=0.8, color="tab:gray", alpha=0.8, label="F along the push")
    axes[0].set_ylabel("force on object (N)")
    theta = np.where(trial.fresh, trial.theta, np.nan)
    axes[1].plot(t, np.rad2deg(theta), lw=0.8, color="tab:orange", label="measured tilt θ")
    axes[1].set_ylabel("tilt θ (deg)")
    axes[2].plot(t, pivot_torque(geometry, trial.p, trial.force), lw=0.8, color="black")
    axes[2].set_ylabel("torque about pivot (N m)")
    axes[2].set_xlabel("time (s)")
    if trial.phase is not None:
        for phase in ("push", "retract"):
            inside = trial.phase == phase
            if inside.any():
                for ax in axes:
                    ax.fill_between(
                        t,
                        0,
                        1,
                        where=inside,
                        transform=ax.get_xaxis_transform(),
                        color=PHASE_COLORS[phase],
                        alpha=0.08,
                        label=phase if ax is axes[0] else None,
                    )
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].legend(fontsize=8, loc="upper right")
    axes[0].set_title(title or "raw trial data")
    fig.tight_layout()
    return save_figure(fig, path)


def _mpc_ok(rows: Sequence[Row]) -> list[Row]:
    return [r for r in rows if r["controller"] == "mpc" and r["status"] == "ok"]


def plot_error_vs_eta(rows: Sequence[Row], path: str | Path, relative: bool) -> Path:
    """Error of the combined estimate against eta for m, z_c and theta*: a box plot over the
    accepted MPC runs of all objects per eta, each object's runs overlaid as markers."""
    ok = _mpc_ok(rows)
    etas = sorted({float(r["eta"]) for r in rows})
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (p, (label, unit, scale)) in zip(axes, DISPLAY.items(), strict=True):
        get = rel_error("combined", p) if relative else abs_error("combined", p)
        k = 100.0 if relative else scale
        data = [[k * get(r) for r in ok if abs(float(r["eta"]) - e) < 1e-9] for e in etas]
        positions = np.arange(len(etas))
        if any(data):
            ax.boxplot(
                [d if d else [math.nan] for d in data],
                positions=positions,
                widths=0.5,
                showfliers=False,
            )
        for obj in paper.OBJECTS:
            for i, e in enumerate(etas):
                v = [
                    k * get(r) for r in ok if r["object"] == obj and abs(float(r["eta"]) - e) < 1e-9
                ]
                offset = (paper.OBJECTS.index(obj) - 1.5) * 0.08
                ax.plot(
                    [i + offset] * len(v),
                    v,
                    MARKERS[obj],
                    color=OBJECT_COLORS[obj],
                    ms=5,
                    alpha=0.8,
                    label=obj if i == 0 else None,
                )
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_xticks(positions, [f"{e:g}" for e in etas])
        ax.set_xlabel("safety margin η")
        ax.set_ylabel(f"{label} error ({'%' if relative else unit})")
        ax.set_title(f"{label}: {'relative' if relative else 'absolute'} error")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper right", fontsize=8, ncols=len(labels))
    fig.suptitle("combined estimate vs truth, accepted MPC runs", fontsize=10, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.92))
    return save_figure(fig, path)


def plot_cycle_vs_mass(rows: Sequence[Row], path: str | Path) -> Path:
    """Push-retract cycle time against object mass, per eta and controller, with the
    paper's Table III (constant 5 mm/s) as open markers: the paper's "cycle grows with
    mass" trend and what MPC speed scheduling does to it."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    styles = {"mpc": ("o", "sim MPC"), "constant": ("s", "sim constant 5 mm/s")}
    for (_, eta, ctrl), g in group_rows(rows).items():
        v = g.values("cycle_s")
        mass = g.values(param_column("truth", "mass"))
        if not v or not mass:
            continue
        marker, label = styles.get(ctrl, ("^", ctrl))
        shift = 1.04 if ctrl == "constant" else 1.0  # side by side on the log axis
        ax.plot(
            [mass[0] * shift] * len(v),
            v,
            marker,
            color=ETA_COLORS.get(eta, "k"),
            ms=6,
            alpha=0.85,
            label=f"{label}, η {eta:g}",
        )
    for (obj, eta), timing in paper.TIMES.items():
        if timing.cycle_s is None:
            continue
        ax.plot(
            paper.GROUND_TRUTH[obj].mass_kg * 0.96,
            timing.cycle_s,
            "^",
            mfc="none",
            color=ETA_COLORS.get(eta, "k"),
            ms=8,
            label=f"paper (constant 5 mm/s), η {eta:g}",
        )
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="upper left")
    ax.set_xscale("log")
    ticks = [0.2, 0.5, 1.0, 2.0, 5.0]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("object mass (kg)")
    ax.set_ylabel("push-retract cycle time (s)")
    ax.set_title("cycle time vs mass")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return save_figure(fig, path)


def representative(rows: Sequence[Row]) -> Row | None:
    """The run the single-trial figures show: box, eta 0.1, MPC, lowest seed, with a log;
    else the first run that has a log."""
    logged = [r for r in rows if r.get("trial")]
    logged.sort(
        key=lambda r: (
            r["object"] != "box",
            abs(float(r["eta"]) - paper.BOX_ETA),
            r["controller"] != "mpc",
            r["status"] != "ok",
            r["seed"],
        )
    )
    return logged[0] if logged else None


def make_figures(rows: Sequence[Row], out_dir: str | Path) -> list[str]:
    """Write every figure the rows support into out_dir; returns their file names."""
    from tipdrake.estimation.estimate import estimate
    from tipdrake.trial import read_trial

    out_dir = Path(out_dir)
    written = []
    rep = representative(rows)
    if rep is not None and (out_dir / f"{rep['trial']}.csv").exists():
        trial = read_trial(out_dir / f"{rep['trial']}.csv")
        title = f"{rep['object']}, η = {rep['eta']:g}, {rep['controller']}, seed {rep['seed']}"
        plot_live(trial, out_dir / "fig_live.png", title=f"raw data: {title}")
        plot_fit(estimate(trial), out_dir / "fig_fit.png", title=title)
        written += ["fig_live.png", "fig_fit.png"]
    if _mpc_ok(rows):
        plot_error_vs_eta(rows, out_dir / "fig_error_abs.png", relative=False)
        plot_error_vs_eta(rows, out_dir / "fig_error_rel.png", relative=True)
        written += ["fig_error_abs.png", "fig_error_rel.png"]
    if any(math.isfinite(float(r["cycle_s"])) for r in rows):
        plot_cycle_vs_mass(rows, out_dir / "fig_cycle_vs_mass.png")
        written.append("fig_cycle_vs_mass.png")
    return written
