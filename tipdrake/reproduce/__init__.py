"""Reproduce the paper's evidence in simulation: sweep, results.csv, report.md, figures.

    from tipdrake.reproduce import reproduce
    reproduce("reproduce_out", quick=True, jobs=2)   # what `tipdrake reproduce --quick` does

Modules: sweep (the runs, in parallel processes), results (results.csv), report (report.md
from results.csv), figures (PNGs from results.csv and the trial logs), pipeline (the whole
thing end to end). `python -m tipdrake.reproduce --readme-table DIR` prints the headline
table for the README.
"""

from tipdrake.reproduce.pipeline import readme_table, render_outputs, reproduce
from tipdrake.reproduce.report import headline_table, render_report, write_report
from tipdrake.reproduce.results import COLUMNS, read_results, write_results
from tipdrake.reproduce.sweep import RunSpec, plan, run_one, run_sweep

__all__ = [
    "COLUMNS",
    "RunSpec",
    "headline_table",
    "plan",
    "read_results",
    "readme_table",
    "render_outputs",
    "render_report",
    "reproduce",
    "run_one",
    "run_sweep",
    "write_report",
    "write_results",
]
