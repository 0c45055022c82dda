"""`python -m tipdrake.reproduce --readme-table DIR | --report DIR | --update-readme DIR |
--update-headline`.

--readme-table prints the headline table (markdown) of DIR/results.csv, so the README's
"Results" section is generated from a sweep's output, never typed. --report re-draws the
figures and report.md of DIR from its results.csv without simulating anything.
--update-readme writes DIR's headline table into README.md between its results markers.
--update-headline copies docs/performance.md's headline figures into README.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tipdrake.errors import UsageError
from tipdrake.reproduce.report import RESULTS_CSV


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tipdrake.reproduce", description=__doc__)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--readme-table", metavar="DIR", help="print DIR's headline table")
    group.add_argument("--report", metavar="DIR", help="re-render DIR's figures and report.md")
    group.add_argument(
        "--update-readme", metavar="DIR", help="write DIR's headline table into README.md"
    )
    group.add_argument(
        "--update-headline",
        action="store_true",
        help="copy docs/performance.md's headline figures into README.md",
    )
    args = parser.parse_args(argv)
    if args.update_headline:
        from tipdrake.reproduce.readme import update_headline

        try:
            update_headline(Path("README.md"), Path("docs") / "performance.md")
        except UsageError as e:
            print(f"{parser.prog}: error: {e}", file=sys.stderr)
            return 2
        print("README.md: headline figures updated")
        return 0
    out_dir = Path(args.readme_table or args.report or args.update_readme)
    try:
        if not (out_dir / RESULTS_CSV).is_file():
            raise UsageError(f"{out_dir / RESULTS_CSV}: not found (run tipdrake reproduce)")
        if args.readme_table:
            from tipdrake.reproduce.pipeline import readme_table

            print(readme_table(out_dir))
        elif args.update_readme:
            from tipdrake.reproduce.readme import update_readme

            update_readme(Path("README.md"), out_dir)
            print("README.md: results section updated")
        else:
            from tipdrake.reproduce.pipeline import render_outputs

            print(render_outputs(out_dir))
    except UsageError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
