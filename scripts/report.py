"""Turn an evaluation's records into a Markdown report: `python scripts/report.py EVAL_DIR [--out docs]`.

EVAL_DIR is either a benchmark root (scripts/benchmark.py: <part>/<condition>/seed<T>/noise<N>/<task>/...;
writes <out>/results.md, figures/ and a copy of the records in records/, from which it can be rebuilt:
`python scripts/report.py docs/records --out docs`), or one evaluation with <task>/episodes.csv and
<task>/records.csv (outputs/evaluate/<name>/ or a training run's rollouts/epoch_NNN/; writes
<out>/results.md and its figures in <out>/results/).
"""

from __future__ import annotations

import argparse

from vla.eval.benchmark_report import is_benchmark_root, write_report
from vla.eval.results_report import build_report, load_evaluation


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("eval_dir")
    parser.add_argument("--out", default="docs")
    parser.add_argument("--horizon", type=int, default=16)
    parser.add_argument(
        "--command", default="", help="the command that produced the records, quoted in the report"
    )
    parser.add_argument("--wall-time", default="", help="its wall time, quoted in the report")
    args = parser.parse_args()
    if is_benchmark_root(args.eval_dir):
        print(write_report(args.eval_dir, args.out, command=args.command))
        return
    results, records = load_evaluation(args.eval_dir)
    print(build_report(results, records, args.out, args.horizon, args.command, args.wall_time))


if __name__ == "__main__":
    main()
