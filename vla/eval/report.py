"""Per-strategy summaries of rollout results (the tables are in vla.eval.artifacts)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vla.eval.rollout import EpisodeResult
from vla.eval.stats import wilson_interval


def summarize(results: Sequence[EpisodeResult]) -> dict[str, dict]:
    """Per strategy (in first-seen order): success rate with its Wilson 95% interval, lengths, samples."""
    out: dict[str, dict] = {}
    for name in dict.fromkeys(r.strategy for r in results):
        rows = [r for r in results if r.strategy == name]
        wins = sum(r.success for r in rows)
        low, high = wilson_interval(wins, len(rows))
        out[name] = {
            "successes": wins,
            "episodes": len(rows),
            "success_rate": wins / len(rows),
            "success_low": low,
            "success_high": high,
            "mean_length": float(np.mean([r.length for r in rows])),
            "samples_per_episode": float(np.mean([r.num_samples for r in rows])),
        }
    return out
