"""Summaries and tables of rollout results."""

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


def format_success_table(summary: dict[str, dict], title: str = "") -> str:
    lines = [f"### {title}"] if title else []
    lines += [
        "| strategy | success | rate | 95% CI (Wilson) | mean length | samples/episode |",
        "|---|---|---|---|---|---|",
    ]
    for name, row in summary.items():
        lines.append(
            f"| {name} | {row['successes']}/{row['episodes']} | {row['success_rate']:.0%} | "
            f"[{row['success_low']:.0%}, {row['success_high']:.0%}] | {row['mean_length']:.1f} | "
            f"{row['samples_per_episode']:.1f} |"
        )
    return "\n".join(lines)
