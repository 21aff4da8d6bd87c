"""Two runs compared paired on the initial states they share, e.g. the pretrained vision tower against the
same tower with random weights (both grids on one seed set, so every initial state is in both):

    python scripts/compare_runs.py outputs/benchmark/lift_vision outputs/benchmark/lift_vision_random \
        --strategy fixed_h16 --labels pretrained random [--out docs/vision/pretrained_vs_random.md]

A and B are benchmark roots, their report's records/ copies, or single evaluations. --shared-only pairs
the states both have when one run evaluated more of them (e.g. 40 states per block against 25). Prints the markdown
table (per task, and task-averaged per condition) and a JSON line of the rows last.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vla.report.compare import compare_runs, comparison_markdown
from vla.utils.io import atomic_path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_a", type=Path)
    parser.add_argument("run_b", type=Path)
    parser.add_argument(
        "--strategy", required=True, help="the strategy of run A (and of B, unless --strategy-b)"
    )
    parser.add_argument("--strategy-b", default=None)
    parser.add_argument("--labels", nargs=2, default=("a", "b"), metavar=("A", "B"))
    parser.add_argument("--seed-set", default=None, help="pilot | main | confirm (default: main once run)")
    parser.add_argument(
        "--shared-only",
        action="store_true",
        help="pair only the initial states both runs evaluated (default: a state only one run has is an error)",
    )
    parser.add_argument(
        "--parts",
        nargs="+",
        default=None,
        help="the grid parts to read in both runs, e.g. instruction_goal (default: those a report tables, "
        "which leave out parts that name a checkpoint)",
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="also write the table here (and a .json beside)"
    )
    args = parser.parse_args()
    rows = compare_runs(
        args.run_a,
        args.run_b,
        args.strategy,
        args.strategy_b,
        tuple(args.labels),
        args.seed_set,
        args.shared_only,
        args.parts,
    )
    table = comparison_markdown(rows)
    print(table)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(args.out) as tmp:
            tmp.write_text(table)
        with atomic_path(args.out.with_suffix(".json")) as tmp:
            tmp.write_text(json.dumps(rows, indent=1) + "\n")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
