"""Do LIBERO starts depend on what the env did before? (issue #44)

    python scripts/check_reset_determinism.py record OUT.npz [--suites libero_spatial libero_object]
        [--states 50] [--reverse]
    python scripts/check_reset_determinism.py compare A.npz B.npz

`record` resets every task's official init states 0..N-1 in one env per task, each right after the one
before (the evaluation's order; `--reverse`: N-1..0), and saves the starts (full simulator state and
observation, after the wait steps). `compare` prints, per task, the states whose starts are not
bit-identical in the two files and by how much. Run `record` on the code to judge (e.g. a worktree of
an old commit, with this file and vla/envs/determinism.py copied in) and on the fixed code, whose
starts are those of a fresh env; `--reverse` on the fixed code checks that order does not matter.
"""

from __future__ import annotations

import argparse
import sys
import time

from vla.envs.determinism import (
    difference_rows,
    format_rows,
    load_starts,
    official_starts,
    save_starts,
)
from vla.envs.libero import official_states
from vla.envs.libero_tasks import NUM_OFFICIAL_STATES, suite_tasks


def record(out: str, suites: list[str], count: int, reverse: bool) -> None:
    starts = {}
    for task in [t for suite in suites for t in suite_tasks(suite)]:
        began = time.monotonic()
        starts[task] = official_starts(task, count, reverse=reverse)
        print(f"{task}: {count} starts in {time.monotonic() - began:.0f} s", flush=True)
        save_starts(out, starts)  # after every task: a stopped run keeps what it measured


def compare(a: str, b: str) -> None:
    first, second = load_starts(a), load_starts(b)
    sizes = {task: official_states(task).shape[1] for task in first}  # (time, qpos, qvel) per task
    counts = {len(by_seed) for by_seed in first.values()}
    print(format_rows(difference_rows(first, second, sizes), max(counts, default=0)))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="reset official states in order and save the starts")
    rec.add_argument("out")
    rec.add_argument("--suites", nargs="+", default=["libero_spatial", "libero_object"])
    rec.add_argument("--states", type=int, default=NUM_OFFICIAL_STATES)
    rec.add_argument("--reverse", action="store_true", help="reset states N-1..0 instead of 0..N-1")
    cmp = sub.add_parser("compare", help="the states whose starts differ between two recordings")
    cmp.add_argument("a")
    cmp.add_argument("b")
    args = parser.parse_args(argv)
    if args.command == "record":
        if not 1 <= args.states <= NUM_OFFICIAL_STATES:
            sys.exit(f"--states must be in 1..{NUM_OFFICIAL_STATES}, got {args.states}")
        record(args.out, args.suites, args.states, args.reverse)
    else:
        compare(args.a, args.b)


if __name__ == "__main__":
    main()
