"""Seed blocks (a training seed x noise seed each): how many an interval may rest on, what each block's value
is, and whether the blocks share their initial states. An interval over seed blocks needs more than two
(../shared/docs/benchmark-protocol.md): with two it is about the range of their two means, so an average
over tasks then takes the bootstrap over tasks and the tables give each block's value."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import TYPE_CHECKING

from vla.report.intervals import MIN_SEED_BLOCKS, interval_kind

if TYPE_CHECKING:  # these helpers read an Analysis (which takes `interval_kind` from vla.report.intervals)
    from vla.report.analysis import Analysis

__all__ = ["MIN_SEED_BLOCKS", "average_interval_kind", "block_values", "blocks_share_states", "interval_kind"]


def average_interval_kind(a: Analysis, condition: str, tasks: Sequence[str], over_tasks: bool = False) -> str:
    """`interval_kind` of the task averages over `tasks` (the fewest blocks any main strategy has there)."""
    counts = []
    for t in tasks:
        found = [n for s in a.strategies() if (n := len({e.block.seeds for e in a.by[(condition, t, s)]}))]
        if found:
            counts.append(min(found))
    return interval_kind(counts, over_tasks) if counts else "blocks"


def block_values(
    a: Analysis, condition: str, strategy: str, tasks: Sequence[str]
) -> dict[tuple[int, int], float]:
    """Per seed block (training seed, noise seed): the task-averaged success within that block, what a
    table shows beside an average whose interval cannot rest on two blocks."""
    out = {}
    for seeds in sorted({e.block.seeds for t in tasks for e in a.by[(condition, t, strategy)]}):
        rows = [
            r for t in tasks if (r := [e for e in a.by[(condition, t, strategy)] if e.block.seeds == seeds])
        ]
        out[seeds] = a.task_mean(rows)
    return out


def blocks_share_states(a: Analysis) -> bool:
    """Whether the seed blocks of each task ran the same initial states (LIBERO's official states under
    every training seed): the blocks are then paired on those states, not independent samples of them."""
    states = defaultdict(set)  # (condition, task, seeds) -> its initial-state seeds
    for e in a.episodes:
        states[(e.block.condition, e.result.task, e.block.seeds)].add(e.result.seed)
    by_task = defaultdict(list)
    for (condition, task, _), seeds in states.items():
        by_task[(condition, task)].append(frozenset(seeds))
    several = [v for v in by_task.values() if len(v) > 1]
    return bool(several) and all(len(set(v)) == 1 for v in several)
