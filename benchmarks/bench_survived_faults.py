"""The faults a committed campaign's trials survived, run again with the current code: how
each ends now (stopped, reported, harmless, undetected).

    python benchmarks/bench_survived_faults.py [--campaign docs/campaign] [--jobs 2]

A survived fault is one whose trial was accepted (`fault_outcome` harmless or reported).
Its spec is redrawn from the campaign's seed and index (trial i depends on them alone), so
this reruns exactly those trials. Prints one line per trial, with the warnings its estimate
raised, then the tally.
"""

from __future__ import annotations

import argparse
import collections
import json
import tempfile
from pathlib import Path

import pyarrow.parquet as pq

from tipdrake.campaign.engine import run_local
from tipdrake.campaign.plan import draw_spec


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default="docs/campaign", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    settings = json.loads((args.campaign / "campaign.json").read_text())
    objects = () if settings["objects"] == "random" else tuple(settings["objects"].split(","))
    rows = pq.read_table(args.campaign / "results.parquet").to_pylist()
    survived = [r for r in rows if r["fault_outcome"] in ("harmless", "reported")]
    specs = [draw_spec(settings["seed"], r["index"], objects, settings["faults"]) for r in survived]
    before = {r["index"]: r["fault_outcome"] for r in survived}
    print(f"{len(specs)} trials of {args.campaign} survived their fault; running them again")
    now: list[dict] = []

    def show(row: dict) -> None:
        now.append(row)
        print(
            f"trial {row['index']:3d} {row['fault']:<12} {before[row['index']]:<9} -> "
            f"{row['fault_outcome']:<10} {row['status']:<7} warnings [{row['warnings']}] "
            f"{row['reason'][:60]}",
            flush=True,
        )

    run_local(specs, Path(tempfile.mkdtemp(prefix="bench_survived_")), args.jobs, show)
    tally = collections.Counter((r["fault"], r["fault_outcome"]) for r in now)
    print()
    for (fault, outcome), count in sorted(tally.items()):
        print(f"{fault:<12} {outcome:<11} {count}")


if __name__ == "__main__":
    main()
