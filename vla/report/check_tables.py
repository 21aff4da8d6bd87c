"""Renderers of the report's checks (vla.report.checks): AAC's entropy along the chunk, with the sentence its
three measures give, and the successes near the cap. Nothing here computes a statistic."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vla.report.tables import _by_strategy


def entropy_profile_table(profiles: Sequence[dict], label: str = "task") -> list[str]:
    """`checks.entropy_profiles` (or `suite_entropy_profiles`, `label` suite): mean E(t) at every t, then
    the three measures of a rise along the chunk (slope, mean E(H-1) - E(0), share of replans rising) and
    the trend they agree on."""
    if not profiles:
        return []
    horizon = len(profiles[0]["mean_entropy"])
    head = " | ".join(f"E({t})" for t in range(horizon))
    lines = [
        f"| condition | {label} | phase | replans | {head} | slope per step | mean E(H-1) - E(0) "
        "| replans with E(H-1) > E(0) | trend |",
        "|---" * (horizon + 8) + "|",
    ]
    for p in profiles:
        cells = " | ".join(f"{e:.2f}" for e in p["mean_entropy"])
        lines.append(
            f"| {p['condition']} | {p['task']} | {p['phase']} | {p['replans']} | {cells} | "
            f"{p['slope']:+.3f} | {p['change']:+.2f} | {100 * p['rises']:.0f}% | {p['trend']} |"
        )
    return [*lines, ""]


def _name(p: dict) -> str:
    return f"{p['task']} ({p['condition']})"


def _measures(p: dict) -> str:
    return f"slope {p['slope']:+.3f}, mean E(H-1) - E(0) {p['change']:+.2f}, {100 * p['rises']:.0f}% rising"


def entropy_verdict(profiles: Sequence[dict]) -> str:
    """One sentence from the numbers: does the entropy rise along the chunk (all three measures agreeing,
    `checks.profile_trend`), and is it higher near contact?"""
    overall = [p for p in profiles if p["phase"] == "all"]
    if not overall:
        return "No AAC entropy records: nothing to say about the entropy profile."
    rising = [f"{_name(p)}: {_measures(p)}" for p in overall if p["trend"] == "rising"]
    mixed = [f"{_name(p)}: {_measures(p)}" for p in overall if p["trend"] == "mixed"]
    falling = [_name(p) for p in overall if p["trend"] == "falling"]
    contact = {(p["condition"], p["task"]): p for p in profiles if p["phase"] == "contact"}
    higher = [
        _name(p)
        for p in overall
        if (c := contact.get((p["condition"], p["task"])))
        and np.mean(c["mean_entropy"]) > np.mean(p["mean_entropy"])
    ]
    return (
        f"Mean E(t) rises along the chunk (slope, mean E(H-1) - E(0) and the majority of replans all agreeing) "
        f"in {len(rising)} of {len(overall)} cells"
        + (f" ({'; '.join(rising)})" if rising else "")
        + (f"; the three disagree in {'; '.join(mixed)}" if mixed else "")
        + (f"; it falls by all three in {', '.join(falling)}" if falling else "")
        + f". It is higher in contact chunks than overall in {len(higher)} of {len(contact)} cells with contact "
        "chunks. AAC's premise needs it to rise where the policy is unsure, e.g. near contact."
    )


def near_cap_table(counts: Sequence[dict]) -> list[str]:
    """`checks.near_cap_counts`: per main strategy and cell, its successes in the last part of the cap, out
    of all its successes."""
    if not counts:
        return []
    cells = list(dict.fromkeys((c["condition"], c["task"]) for c in counts))
    caps = {
        k: sorted({x for c in counts if (c["condition"], c["task"]) == k for x in c["caps"]}) for k in cells
    }
    heads = [f"{t} / {cond} (cap {'/'.join(map(str, caps[(cond, t)]))})" for cond, t in cells]
    by = {(c["strategy"], c["condition"], c["task"]): c for c in counts}
    table = {}  # strategy -> its cells, then the total
    for s in dict.fromkeys(c["strategy"] for c in counts):
        row = [by.get((s, cond, t)) for cond, t in cells]
        text = ["—" if c is None else f"{c['near_cap']} of {c['successes']}" for c in row]
        near, wins = sum(c["near_cap"] for c in row if c), sum(c["successes"] for c in row if c)
        table[s] = [*text, f"{near} of {wins}"]
    return [*_by_strategy(table, heads, "total", "cell"), ""]
