"""The README's Results section is the committed sweep's headline table, not typed."""

from pathlib import Path

from tipdrake.reproduce.readme import current_block, results_block

ROOT = Path(__file__).resolve().parents[1]


def test_readme_results_are_generated_from_the_committed_sweep():
    assert current_block(ROOT / "README.md") == results_block(ROOT / "docs" / "results")
