"""End to end: run the sweep, then results.csv -> figures -> report.md in one directory.

Output directory layout:

    DIR/results.csv         one row per run (tipdrake.reproduce.results.COLUMNS)
    DIR/sweep.json          how the sweep was run: command, jobs, CPUs, wall-clock time
    DIR/report.md           the paper's tables with our numbers (rendered from results.csv)
    DIR/fig_*.png           the figures (tipdrake.reproduce.figures)
    DIR/trials/NAME.csv|json|_fit.png   every run's log and fit plot

results.csv is rewritten after every finished run, so an interrupted sweep keeps its rows
and `python -m tipdrake.reproduce --report DIR` renders what is there.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from tipdrake import paper
from tipdrake.reproduce.report import (
    RESULTS_CSV,
    SWEEP_JSON,
    headline_table,
    write_report,
)
from tipdrake.reproduce.results import read_results, write_results
from tipdrake.reproduce.sweep import plan, run_sweep

TRIALS_DIR = "trials"


def reproduce(
    out_dir: str | os.PathLike,
    quick: bool = False,
    jobs: int | None = None,
    seeds: int | None = None,
    objects: Sequence[str] = paper.OBJECTS,
    etas: Sequence[float] = paper.ETAS,
    command: str = "",
    stream=None,
    engine: str = "local",
    address: str | None = None,
) -> Path:
    """Run the sweep (see sweep.plan) into out_dir and render its figures and report.

    Returns the path of report.md. `command` is recorded in sweep.json for the report.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    specs = plan(quick, objects=objects, etas=etas, seeds=seeds)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(specs)))
    results_path = out_dir / RESULTS_CSV
    start = time.perf_counter()
    stream = stream if stream is not None else sys.stderr
    print(
        f"tipdrake reproduce: {len(specs)} runs on {jobs} "
        f"{'process(es)' if engine == 'local' else 'Ray CPU(s)'} -> {out_dir}",
        file=stream,
        flush=True,
    )
    rows = run_sweep(
        specs,
        jobs=jobs,
        trials_dir=out_dir / TRIALS_DIR,
        on_done=lambda done: write_results(done, results_path),
        stream=stream,
        engine=engine,
        address=address,
    )
    write_results(rows, results_path)
    info = {
        "command": command or f"tipdrake reproduce{' --quick' if quick else ''}",
        "quick": quick,
        "runs": len(specs),
        "jobs": jobs,
        "engine": engine,
        "cpus": os.cpu_count(),
        "elapsed_s": time.perf_counter() - start,
    }
    (out_dir / SWEEP_JSON).write_text(json.dumps(info, indent=2) + "\n")
    return render_outputs(out_dir)


def render_outputs(out_dir: str | os.PathLike) -> Path:
    """Figures and report.md from DIR/results.csv (and DIR/trials); returns report.md."""
    from tipdrake.reproduce.figures import make_figures

    out_dir = Path(out_dir)
    make_figures(read_results(out_dir / RESULTS_CSV), out_dir)
    return write_report(out_dir)


def readme_table(out_dir: str | os.PathLike) -> str:
    """The report's headline table as markdown, for the README's "Results" section."""
    return headline_table(read_results(Path(out_dir) / RESULTS_CSV))
