"""What an interval over seed blocks may rest on: more than two blocks (../shared/docs/benchmark-protocol.md).
With two, an interval is about the range of their two means, so an average over tasks takes the bootstrap
over tasks instead. Pure counting, read by the analysis and by the report's block helpers alike."""

from __future__ import annotations

from collections.abc import Sequence

MIN_SEED_BLOCKS = 3  # an interval over seed blocks needs more than two


def interval_kind(block_counts: Sequence[int], over_tasks: bool = False) -> str:
    """How the interval of an average over tasks with `block_counts` seed blocks each is drawn: `blocks`
    (over seed blocks) where every task has more than two (`MIN_SEED_BLOCKS`); with two, `tasks` (over
    tasks, stratified by suite) where there are several, else `episodes` (one task's episodes within each
    block). One block is resampled as the seed-block bootstrap does: its episodes, tasks held fixed.
    `over_tasks`: over tasks wherever there are several."""
    few = 1 < min(block_counts) < MIN_SEED_BLOCKS
    if len(block_counts) > 1 and (over_tasks or few):
        return "tasks"
    return "episodes" if few else "blocks"
