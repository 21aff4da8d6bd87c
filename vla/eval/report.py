"""Per-strategy summaries of rollout results (the tables are in vla.eval.artifacts)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vla.eval.rollout import EpisodeResult
from vla.eval.stats import usable_pairs, wilson_interval


def summarize(results: Sequence[EpisodeResult]) -> dict[str, dict]:
    """Per strategy (in first-seen order): success rate with its Wilson 95% interval, lengths, samples.

    An episode whose env worker kept dying has no outcome: its pair is left out for every strategy
    (`dropped_pairs`), and `errors` counts this strategy's errored episodes."""
    kept, dropped = usable_pairs(results)
    out: dict[str, dict] = {}
    for name in dict.fromkeys(r.strategy for r in results):
        rows = [r for r in kept if r.strategy == name]
        wins = sum(r.success for r in rows)
        low, high = wilson_interval(wins, len(rows))
        nan = float("nan")
        out[name] = {
            "successes": wins,
            "episodes": len(rows),
            "success_rate": wins / len(rows) if rows else nan,
            "success_low": low,
            "success_high": high,
            "mean_length": float(np.mean([r.length for r in rows])) if rows else nan,
            "samples_per_episode": float(np.mean([r.num_samples for r in rows])) if rows else nan,
            "errors": sum(1 for r in results if r.strategy == name and r.error),
            "dropped_pairs": dropped,
        }
    return out
