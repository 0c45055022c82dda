"""The README's generated blocks: its Results section is the committed sweep's headline
table, and its headline figures are docs/performance.md's, neither typed by hand."""

from pathlib import Path

import pytest

from tipdrake.errors import UsageError
from tipdrake.reproduce.readme import (
    current_block,
    headline_block,
    record_headline,
    results_block,
    update_headline,
)

ROOT = Path(__file__).resolve().parents[1]


def test_readme_results_are_generated_from_the_committed_sweep():
    assert current_block(ROOT / "README.md") == results_block(ROOT / "docs" / "results")


def test_readme_headline_figures_are_docs_performance():
    assert headline_block(ROOT / "README.md") == headline_block(ROOT / "docs" / "performance.md")


def test_a_recorded_headline_figure_reaches_the_readme(tmp_path):
    perf, readme = tmp_path / "performance.md", tmp_path / "README.md"
    table = "| what | measured | target |\n|---|---|---|\n| fit time (bench) | 5 ms | 2 ms |"
    perf.write_text(f"# P\n\n<!-- headline:begin -->\n{table}\n<!-- headline:end -->\n")
    readme.write_text("# R\n\n<!-- headline:begin -->\nold\n<!-- headline:end -->\n\nend\n")
    record_headline(perf, "fit time", "4.1 ms")
    update_headline(readme, perf)
    text = readme.read_text()
    assert "| fit time (bench) | 4.1 ms | 2 ms |" in text and text.endswith("end\n")
    with pytest.raises(UsageError, match="0 headline rows"):
        record_headline(perf, "no such figure", "1")


def test_the_readme_is_short_and_undated():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for dated in ("last time", " ago", "since the ", "before this"):
        assert dated not in text.lower(), dated
