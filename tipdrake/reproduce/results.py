"""results.csv: one row per simulated run, the single source every table and figure reads.

The columns carry SI units in their names (kg, m, rad, N, s) so the file stands on its own;
the report converts to the paper's cm and degrees when it renders. A run that was refused
still keeps whatever estimate it produced (a safety abort near theta* often leaves a valid
fit): `status` and `reason` say whether it counts.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.files import atomic_output

PHASES = ("push", "retract", "combined")
PARAMS = (("mass", "kg"), ("z_c", "m"), ("theta_star", "rad"))

KEY_COLUMNS = ("object", "eta", "controller", "seed")
TEXT_COLUMNS = ("object", "controller", "status", "reason", "safety_fault", "trial")
INT_COLUMNS = ("seed",)
BOOL_COLUMNS = ("toppled",)


def _estimate_columns() -> list[str]:
    cols = [f"{ph}_{p}_{u}" for ph in PHASES for p, u in PARAMS]
    for p, u in PARAMS:
        cols += [f"combined_{p}_ci95_lo_{u}", f"combined_{p}_ci95_hi_{u}"]
    cols += [f"truth_{p}_{u}" for p, u in PARAMS]
    cols += [f"rel_error_{p}" for p, _ in PARAMS]
    return cols


COLUMNS: tuple[str, ...] = (
    *KEY_COLUMNS,
    "status",
    "reason",
    *_estimate_columns(),
    "f_max_n",
    "f_safe_n",
    "fit_ms",
    "cycle_s",
    "max_theta_rad",
    "toppled",
    "safety_fault",
    "sim_s",
    "wall_s",
    "real_time_factor",
    "trial",
)

Row = dict[str, object]


def param_column(phase: str, param: str) -> str:
    """The column of one estimated (or 'truth') parameter, e.g. ('push', 'z_c') -> push_z_c_m."""
    unit = dict(PARAMS)[param]
    return f"{phase}_{param}_{unit}"


def empty_row(obj: str, eta: float, controller: str, seed: int) -> Row:
    """A row with its key set and every measured cell missing (NaN / empty text)."""
    row: Row = {c: math.nan for c in COLUMNS}
    row.update({c: "" for c in TEXT_COLUMNS})
    row.update(object=obj, eta=float(eta), controller=controller, seed=int(seed), toppled=False)
    return row


def row_from_result(row: Row, result) -> Row:
    """Fill `row` from a tipdrake.experiments.TrialResult (the offline refit of its log,
    which is what `tipdrake simulate` reports)."""
    est = result.offline
    row.update(status=result.status, reason=result.reason)
    for phase in PHASES:
        fit = getattr(est, phase)
        if fit is None:
            continue
        for p, _ in PARAMS:
            row[param_column(phase, p)] = float(getattr(fit, p))
        if phase == "combined":
            for p, u in PARAMS:
                lo, hi = getattr(fit, f"{p}_ci95")
                row[f"combined_{p}_ci95_lo_{u}"] = float(lo)
                row[f"combined_{p}_ci95_hi_{u}"] = float(hi)
    if est.truth is not None:
        for p, _ in PARAMS:
            row[param_column("truth", p)] = float(est.truth[p])
    rel = est.rel_error()
    if rel is not None:
        for p, _ in PARAMS:
            row[f"rel_error_{p}"] = float(rel[p])
    row.update(
        f_max_n=float(est.f_max),
        f_safe_n=float(est.f_safe),
        fit_ms=float(est.fit_ms),
        cycle_s=float(result.cycle_s),
        max_theta_rad=float(result.max_theta_true),
        toppled=bool(result.toppled),
        safety_fault=result.fault,
        sim_s=float(result.sim_s),
        wall_s=float(result.wall_s),
        real_time_factor=float(result.real_time_factor),
    )
    return row


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.9g}"
    return str(value)


def write_results(rows: Iterable[Row], path: str | os.PathLike) -> Path:
    """Write results.csv atomically (a crash mid-sweep never leaves half a file)."""
    path = Path(path)
    with atomic_output(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in rows:
            writer.writerow([_cell(row.get(c, "")) for c in COLUMNS])
    return path


def _parse(column: str, text: str) -> object:
    if column in TEXT_COLUMNS:
        return text
    if column in INT_COLUMNS:
        return int(text)
    if column in BOOL_COLUMNS:
        return text.strip().lower() == "true"
    return float(text) if text.strip() else math.nan


def read_results(path: str | os.PathLike) -> list[Row]:
    """Rows of a results.csv with typed cells (floats, NaN where empty). Columns missing from
    the file read as missing cells, so a hand-made CSV with a few columns still renders."""
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames or []
        missing = [c for c in KEY_COLUMNS + ("status",) if c not in header]
        if missing:
            raise UsageError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
        rows = []
        for record in reader:
            row = empty_row(record["object"], float(record["eta"]), record["controller"], 0)
            for column in COLUMNS:
                if column in record and record[column] is not None:
                    row[column] = _parse(column, record[column])
            rows.append(row)
    return rows
