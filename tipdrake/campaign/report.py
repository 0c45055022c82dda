"""A campaign's report: report.md with its figures, from the merged results rows.

It answers a lab's four questions in order: does it ever topple an object, how often does
it refuse and why, how accurate is what it accepts (and do its intervals cover the truth),
and how did each injected fault end. Figures are written next to report.md.
"""

from __future__ import annotations

import collections
import math
from pathlib import Path

import numpy as np

from tipdrake.campaign.run_spec import ACCURATE
from tipdrake.files import atomic_output


def _pct(x: float) -> str:
    return f"{100 * x:.2f} %" if math.isfinite(x) else "n/a"


def _accepted(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["status"] == "ok" and math.isfinite(r["mass_err"])]


def _stat(errors: dict[str, np.ndarray], fn) -> dict[str, float]:
    return {k: float(fn(v)) if len(v) else math.nan for k, v in errors.items()}


def summary(rows: list[dict]) -> dict:
    """The headline figures of a campaign (also what `campaign --json` prints)."""
    ok = _accepted(rows)
    err = {k: np.abs([r[f"{k}_err"] for r in ok]) for k in ("mass", "z_c", "theta_star")}
    ran = [r for r in rows if r["stage"] == "run"]
    margins = [r["margin_deg"] for r in ran if math.isfinite(r["margin_deg"])]
    faults = [r for r in rows if r["fault"] != "none"]
    return {
        "trials": len(rows),
        "toppled": sum(bool(r["toppled"]) for r in rows),
        "accepted": len(ok),
        "refused_before_motion": sum(r["stage"] == "before_motion" for r in rows),
        "refused_during_run": sum(r["stage"] == "run" and r["status"] != "ok" for r in rows),
        "errors": sum(r["stage"] == "error" for r in rows),
        "smallest_margin_deg": min(margins) if margins else math.nan,
        "error_median": _stat(err, np.median),
        "error_p95": _stat(err, lambda v: np.percentile(v, 95)),
        "error_max": _stat(err, np.max),
        "coverage": {
            k: float(np.mean([bool(r[f"{k}_covered"]) for r in ok])) if ok else math.nan
            for k in ("mass", "z_c")
        },
        "faults": dict(collections.Counter((r["fault"], r["fault_outcome"]) for r in faults)),
    }


def _figures(rows: list[dict], out: Path) -> list[str]:
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    from tipdrake.plots import save_figure

    names = []
    ok = _accepted(rows)
    if ok:
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        keys = (("mass_err", "mass"), ("z_c_err", "z_c"), ("theta_star_err", "theta*"))
        for ax, (key, label) in zip(axes, keys, strict=True):
            ax.hist(100 * np.array([r[key] for r in ok]), bins=30, color="tab:blue")
            ax.axvline(0, color="k", lw=0.8)
            ax.set_xlabel(f"{label} error (%)")
        axes[0].set_ylabel("accepted trials")
        fig.suptitle("Error of the accepted estimates")
        fig.tight_layout()
        save_figure(fig, out / "errors.png")
        names.append("errors.png")

        worst = 100 * np.array([max(abs(r["mass_err"]), abs(r["z_c_err"])) for r in ok])
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
        xs = (
            ([r["mass_true"] for r in ok], "mass (kg)", True),
            ([r["d_true"] / r["z_c_true"] for r in ok], "d / z_c", False),
            ([r["eta_applied"] for r in ok], "eta (applied)", True),
        )
        kinds = sorted({r["kind"] for r in ok})
        for ax, (x, label, log) in zip(axes, xs, strict=True):
            x = np.asarray(x)
            for kind in kinds:
                sel = np.array([r["kind"] == kind for r in ok])
                ax.scatter(x[sel], worst[sel], s=14, label=kind)
            ax.axhline(100 * ACCURATE, color="tab:red", lw=0.8, ls="--")
            ax.set_xlabel(label)
            if log:
                ax.set_xscale("log")
                # plain numbers on the decade ticks, none on the crowded minor ones
                ax.xaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
                ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        axes[0].set_ylabel("max(|m err|, |z_c err|) (%)")
        axes[0].legend(fontsize=8)
        fig.suptitle("Accuracy against mass, d / z_c and eta")
        fig.tight_layout()
        save_figure(fig, out / "accuracy.png")
        names.append("accuracy.png")

    reasons = collections.Counter(r["reason_code"] for r in rows if r["status"] != "ok")
    if reasons:
        labels, counts = zip(*sorted(reasons.items(), key=lambda kv: kv[1]), strict=True)
        fig, ax = plt.subplots(figsize=(8, 0.4 * len(labels) + 1.2))
        ax.barh(labels, counts, color="tab:orange")
        ax.set_xlabel("trials")
        ax.set_title("Why trials were refused")
        fig.tight_layout()
        save_figure(fig, out / "refusals.png")
        names.append("refusals.png")
    return names


def _table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines + [""]


def write_report(rows: list[dict], out: Path, settings: dict) -> Path:
    """report.md (and its figures) in `out`; returns its path."""
    s = summary(rows)
    figures = _figures(rows, out)
    by_kind = collections.Counter(r["kind"] for r in rows)
    lines = [
        "# Campaign report",
        "",
        f"{s['trials']} trials; seed {settings.get('seed')}, objects "
        f"{settings.get('objects')}, faults {'on' if settings.get('faults') else 'off'}. "
        "Objects: " + ", ".join(f"{k} {v}" for k, v in sorted(by_kind.items())) + ".",
        "",
        "Rerun with `tipdrake campaign --n {} --seed {} --objects {}{} --out DIR` (the same "
        "rows; only wall_s differs).".format(
            s["trials"],
            settings.get("seed"),
            settings.get("objects"),
            " --faults" if settings.get("faults") else "",
        ),
        "",
        "## Safety",
        "",
        f"- **Toppled: {s['toppled']}** of {s['trials']}.",
        f"- Smallest margin to the true theta* over the trials that ran: "
        f"{s['smallest_margin_deg']:.2f} deg.",
    ]
    toppled = [r for r in rows if r["toppled"]]
    lines += [f"  - toppled: trial {r['index']} ({r['object']}, {r['reason']})" for r in toppled]
    ran = [r for r in rows if r["stage"] == "run"]
    raised = [r for r in ran if r["eta_applied"] > r["eta_requested"] + 1e-9]
    if ran:
        lines.append(
            f"- eta: requested {min(r['eta_requested'] for r in rows):.3f}–"
            f"{max(r['eta_requested'] for r in rows):.3f}; raised to the theta* watchdog's "
            f"floor (before motion or during the push) in {len(raised)} of the {len(ran)} "
            "trials that ran."
        )
    reached = [r for r in rows if r["fault"] != "none" and r["fault_outcome"] != "not reached"]
    if reached:
        ended = collections.Counter(r["fault_outcome"] for r in reached)
        lines.append(
            f"- Injected faults that were reached: {len(reached)}; "
            + ", ".join(f"{k} {v}" for k, v in sorted(ended.items()))
            + "."
        )
    lines += ["", "## Outcomes", ""]
    lines += _table(
        ["outcome", "trials"],
        [
            ["accepted", s["accepted"]],
            ["refused before motion", s["refused_before_motion"]],
            ["refused during the run", s["refused_during_run"]],
            ["error", s["errors"]],
        ],
    )
    reasons = collections.Counter(r["reason_code"] for r in rows if r["status"] != "ok")
    if reasons:
        lines += ["Refusals by reason:", ""]
        lines += _table(["reason", "trials"], [[k, v] for k, v in reasons.most_common()])
    lines += ["## Accuracy of the accepted estimates", ""]
    keys = (("mass", "mass"), ("z_c", "z_c"), ("theta_star", "theta*"))
    lines += _table(
        ["", "median of the absolute error", "p95", "max", "95 % interval covers the truth"],
        [
            [
                label,
                _pct(s["error_median"][k]),
                _pct(s["error_p95"][k]),
                _pct(s["error_max"][k]),
                _pct(s["coverage"][k]) if k in s["coverage"] else "",
            ]
            for k, label in keys
        ],
    )
    if s["faults"]:
        lines += ["## Injected faults and how they ended", ""]
        outcomes = ("stopped", "reported", "harmless", "undetected", "toppled", "not reached")
        kinds = sorted({k for k, _ in s["faults"]})
        lines += _table(
            ["fault", *outcomes],
            [[k, *(s["faults"].get((k, o), 0) for o in outcomes)] for k in kinds],
        )
        lines += [
            "stopped: refused with its reason; reported: accepted, with the estimate's "
            f"warning naming it; harmless: accepted within {100 * ACCURATE:.0f} %, no warning; "
            "undetected: accepted, off by more, no warning; not reached: "
            "refused before motion, or the push had ended before the fault's onset.",
            "",
        ]
    errors = [r for r in rows if r["stage"] == "error"]
    if errors:
        lines += ["## Errors", ""]
        lines += [f"- trial {r['index']}: {r['reason']}" for r in errors] + [""]
    lines += [f"![{name}]({name})" for name in figures]
    path = out / "report.md"
    with atomic_output(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    return path
