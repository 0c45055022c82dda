"""report.md from results.csv: the paper's tables re-laid with our numbers beside the paper's.

Everything here is a pure function of the rows of results.csv (plus the optional sweep.json
the CLI writes beside it, for the sweep's own wall-clock time), so `python -m
tipdrake.reproduce --report DIR` re-renders a report from a CSV alone, and a test can check a
table row against a hand-made CSV.

Conventions: the estimate of a run is the offline refit of its log (what `tipdrake simulate`
prints). Several seeds of one (object, eta, controller) are shown as mean ± SD over the runs
whose status is ok; when none is ok but some produced an estimate, those are shown in
parentheses, so a refused run is visible but never mistaken for an accepted one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tipdrake import paper
from tipdrake.reproduce.results import PARAMS, Row, param_column, read_results

RESULTS_CSV = "results.csv"
REPORT_MD = "report.md"
SWEEP_JSON = "sweep.json"

# Paper units per parameter: (label, unit, scale from SI).
DISPLAY = {
    "mass": ("m", "kg", 1.0),
    "z_c": ("z_c", "cm", 100.0),
    "theta_star": ("θ*", "deg", 180.0 / math.pi),
}
DIGITS = {"mass": 3, "z_c": 3, "theta_star": 3}


@dataclass
class Group:
    """The runs of one (object, eta, controller), over seeds."""

    object: str
    eta: float
    controller: str
    runs: list[Row] = field(default_factory=list)

    @property
    def ok(self) -> list[Row]:
        return [r for r in self.runs if r["status"] == "ok"]

    @property
    def accepted(self) -> bool:
        return bool(self.ok)

    @property
    def usable(self) -> list[Row]:
        """The runs whose numbers are shown: the ok ones, else any that has an estimate."""
        if self.ok:
            return self.ok
        return [r for r in self.runs if _finite(r.get(param_column("combined", "mass")))]

    def values(self, column: str | Callable[[Row], float]) -> list[float]:
        get = column if callable(column) else (lambda r: r.get(column, math.nan))
        return [float(v) for v in map(get, self.usable) if _finite(v)]

    def mean(self, column: str | Callable[[Row], float]) -> float:
        v = self.values(column)
        return sum(v) / len(v) if v else math.nan

    def status(self) -> str:
        n, k = len(self.runs), len(self.ok)
        if k == n:
            return "ok" if n == 1 else f"ok {k}/{n}"
        reasons = sorted(
            {_short(r["reason"] or r["status"]) for r in self.runs if r not in self.ok}
        )
        head = "refused" if k == 0 else f"ok {k}/{n}"
        if any(r["status"] == "error" for r in self.runs):
            head = "error" if k == 0 else head
        return f"{head}: {'; '.join(reasons)}"


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _short(reason: str, limit: int = 90) -> str:
    reason = " ".join(str(reason).split()).replace("|", "/")
    return reason if len(reason) <= limit else reason[: limit - 1] + "…"


def _order(obj: str) -> int:
    return paper.OBJECTS.index(obj) if obj in paper.OBJECTS else len(paper.OBJECTS)


def group_rows(rows: Sequence[Row]) -> dict[tuple[str, float, str], Group]:
    """Rows grouped by (object, eta, controller), in the paper's object order then eta."""
    groups: dict[tuple[str, float, str], Group] = {}
    for r in rows:
        key = (str(r["object"]), round(float(r["eta"]), 6), str(r["controller"]))
        groups.setdefault(key, Group(*key)).runs.append(r)
    return dict(sorted(groups.items(), key=lambda kv: (_order(kv[0][0]), kv[0][0], kv[0][1])))


# ---- cell formatting -------------------------------------------------------------------


def fmt_value(group: Group, column: str | Callable[[Row], float], scale=1.0, digits=3) -> str:
    """mean (± SD when several runs), in parentheses when no run of the group is ok."""
    v = [x * scale for x in group.values(column)]
    if not v:
        return "—"
    mean = sum(v) / len(v)
    text = f"{mean:.{digits}f}"
    if len(v) > 1:
        sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))
        text += f" ± {sd:.{digits}f}"
    return text if group.accepted else f"({text})"


def fmt_percent(group: Group, column: str | Callable[[Row], float]) -> str:
    v = [100.0 * x for x in group.values(column)]
    if not v:
        return "—"
    mean = sum(v) / len(v)
    text = f"{mean:+.2f} %"
    if len(v) > 1:
        sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (len(v) - 1))
        text = f"{mean:+.2f} ± {sd:.2f} %"
    return text if group.accepted else f"({text})"


def _num(x: float | None, digits: int) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def abs_error(phase: str, param: str) -> Callable[[Row], float]:
    """estimate - truth for one phase and parameter, in SI, from a row."""

    def get(r: Row) -> float:
        return float(r[param_column(phase, param)]) - float(r[param_column("truth", param)])

    return get


def rel_error(phase: str, param: str) -> Callable[[Row], float]:
    """(estimate - truth) / truth, re-derived from the row's estimate and truth columns."""

    def get(r: Row) -> float:
        truth = float(r[param_column("truth", param)])
        return abs_error(phase, param)(r) / truth if truth else math.nan

    return get


def truth_in_ci(param: str) -> Callable[[Row], float]:
    """1.0 when the truth lies in the combined estimate's 95 % interval, else 0.0."""
    unit = dict(PARAMS)[param]

    def get(r: Row) -> float:
        lo, hi = r[f"combined_{param}_ci95_lo_{unit}"], r[f"combined_{param}_ci95_hi_{unit}"]
        truth = r[param_column("truth", param)]
        if not all(_finite(x) for x in (lo, hi, truth)):
            return math.nan
        return 1.0 if lo <= truth <= hi else 0.0

    return get


# ---- the tables --------------------------------------------------------------------------


def table_box(rows: Sequence[Row], controller: str = "mpc") -> str:
    """Paper Table I: the box at eta = 0.1 per phase, truth and errors, ours beside theirs."""
    group = group_rows(rows).get(("box", paper.BOX_ETA, controller))
    header = [""]
    for label, unit, _ in DISPLAY.values():
        header += [f"{label} ({unit}) sim", f"{label} paper"]
    if group is None:
        return f"(no box run at eta {paper.BOX_ETA:g} with the {controller} controller)"
    truth = paper.GROUND_TRUTH["box"]
    theirs = {
        "truth": truth,
        "push": paper.BOX_PHASES["push"],
        "retract": paper.BOX_PHASES["retract"],
        "combined": paper.BOX_PHASES["mean"],
    }
    out = []
    names = {
        "truth": "**Ground truth**",
        "push": "Push phase",
        "retract": "Retract phase",
        "combined": "**Combined** (sim: joint fit; paper: mean)",
    }
    for phase, name in names.items():
        cells = [name]
        for p, (_, _, scale) in DISPLAY.items():
            if phase == "truth":  # the same in every run: one value, no spread
                truth_values = group.values(param_column("truth", p))
                cells.append(_num(truth_values[0] * scale if truth_values else None, DIGITS[p]))
            else:
                cells.append(fmt_value(group, param_column(phase, p), scale, DIGITS[p]))
            cells.append(_num(_paper_param(theirs[phase], p), DIGITS[p]))
        out.append(cells)
    cells = ["Absolute error"]
    for p, (_, _, scale) in DISPLAY.items():
        cells.append(fmt_value(group, abs_error("combined", p), scale, DIGITS[p]))
        cells.append(_num(_paper_param(paper.BOX_ABS_ERROR, p), DIGITS[p]))
    out.append(cells)
    cells = ["Relative error"]
    for p in DISPLAY:
        cells.append(fmt_percent(group, rel_error("combined", p)))
        cells.append(f"{_paper_param(paper.BOX_REL_ERROR_PERCENT, p):.3f} % (abs.)")
    out.append(cells)
    note = (
        f"Box, eta = {paper.BOX_ETA:g}, controller {controller}, status {group.status()}, "
        f"{len(group.runs)} run(s)."
    )
    return note + "\n\n" + _table(header, out)


def _paper_param(params: paper.Params, name: str) -> float:
    return {"mass": params.mass_kg, "z_c": params.z_c_cm, "theta_star": params.theta_star_deg}[name]


def table_truth(rows: Sequence[Row]) -> str:
    """Paper Table II: the ground truth the simulation's objects carry vs the paper's."""
    by_object: dict[str, Row] = {}
    for r in rows:
        if _finite(r.get(param_column("truth", "mass"))):
            by_object.setdefault(str(r["object"]), r)
    header = ["Object"]
    for label, unit, _ in DISPLAY.values():
        header += [f"{label} ({unit}) sim", f"{label} paper"]
    out = []
    for obj in sorted(by_object, key=_order):
        r, theirs = by_object[obj], paper.GROUND_TRUTH.get(obj)
        cells = [obj]
        for p, (_, _, scale) in DISPLAY.items():
            cells.append(f"{float(r[param_column('truth', p)]) * scale:.{DIGITS[p]}f}")
            cells.append(_num(_paper_param(theirs, p) if theirs else None, DIGITS[p]))
        out.append(cells)
    return _table(header, out)


def headline_table(rows: Sequence[Row], controller: str = "mpc") -> str:
    """Every object x eta: status, combined relative errors, truth-in-CI and cycle time,
    beside what the paper reports. The README's "Results" table."""
    header = [
        "Object",
        "η",
        "status",
        "m err",
        "z_c err",
        "θ* err",
        "truth in 95 % CI (m, z_c, θ*)",
        "cycle (s)",
        "paper: errors",
        "paper: cycle (s)",
    ]
    out = []
    for (obj, eta, ctrl), g in group_rows(rows).items():
        if ctrl != controller:
            continue
        inside = []
        for p in DISPLAY:
            v = g.values(truth_in_ci(p))
            inside.append(f"{sum(v):.0f}/{len(v)}" if v else "—")
        timing = paper.timing(obj, eta)
        out.append(
            [
                obj,
                f"{eta:g}",
                g.status(),
                *(fmt_percent(g, rel_error("combined", p)) for p in DISPLAY),
                ", ".join(inside),
                fmt_value(g, "cycle_s", 1.0, 1),
                paper.error_claim(obj, eta) or "—",
                _num(timing.cycle_s if timing else None, 1),
            ]
        )
    return _table(header, out)


def table_phase_errors(rows: Sequence[Row], controller: str = "mpc") -> str:
    """Relative error of the push, retract and combined estimates per object and eta: the
    numbers behind the paper's error figures (which give no table)."""
    header = ["Object", "η"]
    for label, _, _ in DISPLAY.values():
        header += [f"{label} push", f"{label} retract", f"{label} combined"]
    out = []
    for (obj, eta, ctrl), g in group_rows(rows).items():
        if ctrl != controller:
            continue
        cells = [obj, f"{eta:g}"]
        for p in DISPLAY:
            cells += [fmt_percent(g, rel_error(ph, p)) for ph in ("push", "retract", "combined")]
        out.append(cells)
    return _table(header, out)


def table_abs_errors(rows: Sequence[Row], controller: str = "mpc") -> str:
    """Absolute error of the combined estimate per object and eta (paper Fig. 8's data)."""
    header = ["Object", "η"] + [f"{lab} err ({unit})" for lab, unit, _ in DISPLAY.values()]
    out = []
    for (obj, eta, ctrl), g in group_rows(rows).items():
        if ctrl != controller:
            continue
        cells = [obj, f"{eta:g}"]
        cells += [
            fmt_value(g, abs_error("combined", p), scale, DIGITS[p] + 1)
            for p, (_, _, scale) in DISPLAY.items()
        ]
        out.append(cells)
    return _table(header, out)


def table_times(rows: Sequence[Row]) -> str:
    """Paper Table III: fit time and push-retract cycle time per object and eta."""
    groups = group_rows(rows)
    keys = sorted({(o, e) for o, e, _ in groups}, key=lambda k: (_order(k[0]), k[0], k[1]))
    header = [
        "Object",
        "η",
        "fit (ms) sim",
        "fit (ms) paper",
        "cycle (s) sim MPC",
        "cycle (s) sim constant",
        "cycle (s) paper (constant 5 mm/s)",
    ]
    out = []
    for obj, eta in keys:
        mpc, const = groups.get((obj, eta, "mpc")), groups.get((obj, eta, "constant"))
        timing = paper.timing(obj, eta)
        fit_group = mpc or const
        out.append(
            [
                obj,
                f"{eta:g}",
                fmt_value(fit_group, "fit_ms", 1.0, 1),
                _num(timing.fit_ms if timing else None, 2),
                fmt_value(mpc, "cycle_s", 1.0, 2) if mpc else "—",
                fmt_value(const, "cycle_s", 1.0, 2) if const else "—",
                _num(timing.cycle_s if timing else None, 3),
            ]
        )
    return _table(header, out)


def table_mpc_vs_constant(rows: Sequence[Row]) -> str:
    """Where both controllers ran on the same object and eta: cycle time and accuracy."""
    groups = group_rows(rows)
    header = [
        "Object",
        "η",
        "status MPC / constant",
        "cycle MPC (s)",
        "cycle constant (s)",
        "MPC / constant",
        "max abs. rel. err MPC",
        "max abs. rel. err constant",
    ]
    out = []
    for (obj, eta, ctrl), mpc in groups.items():
        const = groups.get((obj, eta, "constant"))
        if ctrl != "mpc" or const is None:
            continue
        ratio = mpc.mean("cycle_s") / const.mean("cycle_s")
        out.append(
            [
                obj,
                f"{eta:g}",
                f"{mpc.status()} / {const.status()}",
                fmt_value(mpc, "cycle_s", 1.0, 2),
                fmt_value(const, "cycle_s", 1.0, 2),
                _num(ratio, 2),
                fmt_value(mpc, _max_abs_rel, 100.0, 2) + " %",
                fmt_value(const, _max_abs_rel, 100.0, 2) + " %",
            ]
        )
    if not out:
        return "(no object x eta ran with both controllers)"
    return _table(header, out)


def _max_abs_rel(r: Row) -> float:
    return max(abs(rel_error("combined", p)(r)) for p in DISPLAY)


def table_runs(rows: Sequence[Row], link_logs: bool = True) -> str:
    """Every run: status and reason, simulated and wall time (the sweep's cost). Logs are
    linked only where they sit beside the report (a copied report keeps just the names)."""
    header = ["run", "status", "reason", "sim (s)", "wall (s)", "real-time factor", "log"]
    out = []
    for g in group_rows(rows).values():
        for r in sorted(g.runs, key=lambda r: r["seed"]):
            name = f"{r['object']} η {r['eta']:g} {r['controller']} seed {r['seed']}"
            log = r.get("trial") or "—"
            if r.get("trial") and link_logs:
                log = f"[{r['trial']}]({r['trial']}.csv)"
            out.append(
                [
                    name,
                    r["status"],
                    _short(r["reason"]) or "—",
                    _num(r["sim_s"], 1),
                    _num(r["wall_s"], 1),
                    _num(r["real_time_factor"], 2),
                    log,
                ]
            )
    return _table(header, out)


# ---- the document ------------------------------------------------------------------------

FIGURES = (
    ("fig_live.png", "Raw force, tilt and pivot torque of the box at η = 0.1 (paper Fig. 6)."),
    ("fig_fit.png", "Torque-angle fit with push/retract separation, box η = 0.1 (paper Fig. 7)."),
    ("fig_error_abs.png", "Absolute error vs η, box plots over objects (paper Fig. 8)."),
    ("fig_error_rel.png", "Relative error vs η per object (paper Fig. 9)."),
    ("fig_cycle_vs_mass.png", "Push-retract cycle time vs object mass (paper Table III)."),
)


def _summary(rows: Sequence[Row], sweep: dict | None) -> str:
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    status = ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
    wall = [float(r["wall_s"]) for r in rows if _finite(r.get("wall_s"))]
    lines = [f"- {len(rows)} runs: {status}."]
    if wall:
        lines.append(
            f"- Per-run wall time {min(wall):.0f}–{max(wall):.0f} s "
            f"(sum {sum(wall) / 60:.1f} min of CPU-bound simulation)."
        )
    if sweep:
        lines.append(
            f"- Sweep: `{sweep.get('command', 'tipdrake reproduce')}`, {sweep.get('jobs', '?')} "
            f"worker process(es), wall-clock {float(sweep.get('elapsed_s', math.nan)) / 60:.1f}"
            f" min on {sweep.get('cpus', '?')} CPU(s)."
        )
    return "\n".join(lines)


def render_report(
    rows: Sequence[Row],
    sweep: dict | None = None,
    figures: Sequence[str] = (),
    link_logs: bool = True,
):
    """The whole report.md text from results.csv's rows."""
    parts = [
        "# tipdrake: the paper's experiments in simulation",
        "Generated by `tipdrake reproduce` from `results.csv` (one row per run); every number "
        "below is computed from that file. Estimates are the offline refit of each run's "
        "recorded log, as `tipdrake simulate` reports them. Relative errors are signed "
        "(estimate − truth) / truth; the paper's are magnitudes. Values in parentheses come "
        "from runs that were refused (shown, never counted as accepted).",
        _summary(rows, sweep),
        "## Results per object and η (MPC controller)",
        headline_table(rows),
        "## Table I — box at η = 0.1, per phase",
        table_box(rows),
        "## Table II — ground truth",
        "The simulated objects are authored to the paper's ground truth (models/objects).",
        table_truth(rows),
        "## Errors per phase (relative), per object and η",
        "Push and retract carry finger friction of opposite sign; the joint fit cancels it.",
        table_phase_errors(rows),
        "## Absolute errors of the combined estimate",
        table_abs_errors(rows),
        "## Table III — fit time and push-retract cycle time",
        f"Paper fit times are on an {paper.FIT_CPU}; ours are the offline refit on this "
        "machine, while other runs share its cores. The paper's cycles are at a constant "
        f"{1e3 * paper.CYCLE_SPEED_M_S:g} mm/s; our `constant` controller uses the same speed.",
        table_times(rows),
        "## MPC vs constant speed",
        table_mpc_vs_constant(rows),
    ]
    if figures:
        parts.append("## Figures")
        captions = dict(FIGURES)
        for name in figures:
            parts.append(f"![{captions.get(name, name)}]({name})\n\n{captions.get(name, '')}")
    parts += ["## All runs", table_runs(rows, link_logs)]
    return "\n\n".join(parts) + "\n"


def load_sweep_info(out_dir: str | Path) -> dict | None:
    path = Path(out_dir) / SWEEP_JSON
    return json.loads(path.read_text()) if path.exists() else None


def write_report(out_dir: str | Path) -> Path:
    """Render DIR/report.md from DIR/results.csv (and DIR/sweep.json when present)."""
    out_dir = Path(out_dir)
    rows = read_results(out_dir / RESULTS_CSV)
    figures = [name for name, _ in FIGURES if (out_dir / name).exists()]
    path = out_dir / REPORT_MD
    logs = (out_dir / "trials").is_dir()
    path.write_text(render_report(rows, load_sweep_info(out_dir), figures, link_logs=logs))
    return path
