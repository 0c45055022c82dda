"""A campaign's results on disk: one Parquet file per finished trial, merged into one table.

Each finished trial is written at once as rows/NNNNNN.parquet (written to a temporary name,
then renamed, so a killed worker or campaign leaves either the whole row or nothing). A
rerun reads which indexes are there and skips them. results.parquet is the merge, rebuilt
at the end of every run; campaign.json records the arguments, so a resumed campaign with
other arguments is refused instead of mixing two distributions in one table.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from tipdrake.errors import UsageError
from tipdrake.files import atomic_output

ROWS_DIR = "rows"
RESULTS = "results.parquet"
MANIFEST = "campaign.json"
FORMAT = "tipdrake-campaign/1"


def _row_path(out: Path, index: int) -> Path:
    return out / ROWS_DIR / f"{index:06d}.parquet"


def open_campaign(out: Path, settings: dict) -> None:
    """Create `out` for a campaign with `settings`, or check that it holds the same one."""
    manifest = out / MANIFEST
    wanted = {"format": FORMAT, **settings}
    if manifest.is_file():
        try:
            have = json.loads(manifest.read_text())
        except json.JSONDecodeError as e:
            raise UsageError(f"{manifest}: not a campaign manifest ({e})") from None
        changed = sorted(k for k in set(have) | set(wanted) if have.get(k) != wanted.get(k))
        changed = [k for k in changed if k != "n"]  # a larger n extends the campaign
        if changed:
            raise UsageError(
                f"{out} holds a campaign with other settings ({', '.join(changed)}): "
                "resume it with the same ones, or use another --out"
            )
    elif out.exists() and any(out.iterdir()):
        raise UsageError(f"{out} exists and is not a campaign directory")
    (out / ROWS_DIR).mkdir(parents=True, exist_ok=True)
    with atomic_output(manifest) as tmp:
        tmp.write_text(json.dumps(wanted, indent=2) + "\n")


def finished(out: Path) -> set[int]:
    """Indexes whose row is on disk."""
    rows = out / ROWS_DIR
    if not rows.is_dir():
        return set()
    return {int(p.stem) for p in rows.glob("*.parquet") if p.stem.isdigit()}


def write_row(out: Path, row: dict) -> None:
    """Write one finished trial's row atomically."""
    path = _row_path(out, int(row["index"]))
    table = pa.Table.from_pylist([row])
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp)


def merge(out: Path) -> pa.Table:
    """All finished rows, ordered by index, written to results.parquet and returned."""
    paths = sorted(p for p in (out / ROWS_DIR).glob("*.parquet") if p.stem.isdigit())
    if not paths:
        raise UsageError(f"{out}: no finished trials")
    tables = [pq.read_table(p) for p in paths]
    table = pa.concat_tables(tables, promote_options="permissive").sort_by("index")
    with atomic_output(out / RESULTS) as tmp:
        pq.write_table(table, tmp)
    return table


def read_results(out: Path) -> list[dict]:
    """The merged table as rows (merging first if results.parquet is missing)."""
    path = out / RESULTS
    table = pq.read_table(path) if path.is_file() else merge(out)
    return table.to_pylist()
