"""Does the policy read its instruction? The right / wrong instruction table of a benchmark root whose grid
runs the `wrong_instruction` condition (grid=libero4's instruction_* parts), per suite and per task:

    python scripts/instruction_check.py outputs/benchmark/libero4 [--strategy fixed_h16] [--out FILE.md]

Prints the markdown table, then a JSON line of the suite rows.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vla.eval.benchmark_records import load_benchmark
from vla.report.instruction import instruction_check, instruction_markdown, instruction_parts
from vla.utils.io import atomic_path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("root", type=Path, help="a benchmark root (with its grid.json)")
    parser.add_argument("--strategy", default=None, help="the strategy to table (default: the only one run)")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    grid_file = args.root / "grid.json"
    if not grid_file.exists():
        parser.error(f"{grid_file} does not exist: point at a benchmark root")
    episodes, _ = load_benchmark(args.root, instruction_parts(json.loads(grid_file.read_text())))
    rows = instruction_check(episodes, args.strategy)
    table = instruction_markdown(rows)
    print(table)
    summary = [
        {
            "suite": r.name,
            "tasks": len(r.tasks),
            "pairs": r.pairs,
            "right": r.right,
            "wrong": r.wrong,
            "difference_pp": round(r.difference_pp, 2),
            "p_tasks": r.task_p,
            "p_pairs": r.pair_p,
        }
        for r in rows
    ]
    print(json.dumps(summary))
    if args.out:
        with atomic_path(args.out) as tmp:
            tmp.write_text(table + "\n")


if __name__ == "__main__":
    main()
