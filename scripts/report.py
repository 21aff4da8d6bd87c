"""Turn a run's records into a Markdown report: `python scripts/report.py RUN_DIR [--out docs]`.

RUN_DIR is a benchmark root (scripts/benchmark.py: <part>/<condition>/seed<T>/noise<N>/<task>/...; the
records are copied, gzip-compressed, to <out>/records, from which the report rebuilds byte for byte:
`python scripts/report.py docs/records --out docs --overwrite`), or one evaluation with <task>/episodes.csv,
records.csv and evaluation.json (outputs/evaluate/<name>/ or a training run's rollouts/epoch_NNN/), read
as a benchmark of one block. Writes <out>/results.md and its figures in <out>/figures/. <out> must be new,
empty, or a previous report (then --overwrite replaces it); a folder holding anything else is refused,
unless --alongside lets the report join its files (a README, a registration), which are left untouched,
where results.md, results.json, figures/ and records/ are not there yet.
"""

from __future__ import annotations

import argparse
import sys

from vla.report.benchmark import write_report
from vla.utils.io import OutputExistsError


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir")
    parser.add_argument("--out", default="docs")
    parser.add_argument(
        "--command", default="", help="the command that produced the records, quoted in the report"
    )
    parser.add_argument(
        "--seed-set",
        default=None,
        help="the seed set to table (pilot | main | confirm; default: the one a report's copy names, else main)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the previous report in --out")
    parser.add_argument(
        "--alongside",
        action="store_true",
        help="write into an existing folder of other files (docs/libero), leaving them as they are",
    )
    args = parser.parse_args()
    try:
        text = write_report(
            args.run_dir,
            args.out,
            command=args.command,
            seed_set=args.seed_set,
            overwrite=args.overwrite,
            alongside=args.alongside,
        )
    except OutputExistsError as err:
        sys.exit(f"report: {err}")
    print(text)


if __name__ == "__main__":
    main()
