"""Checks of what a report's comparisons take for granted, computed from the records: that AAC's action
entropy rises along the chunk (the paper's premise), and that no rollout cap cuts successes off (a cap that
censors long successes counts a slow strategy's late success as a failure). Nothing here formats."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vla.eval.caps import CENSORED_SHARE, cap_steps, near_cap
from vla.report.analysis import Analysis
from vla.report.sources import Episode

PHASES = ("approach", "contact", "transport")
RISING_SHARE = 0.5  # a rising profile needs most replans to end higher than they start, not only the fit


# AAC's entropy along the chunk ----------------------------------------------------------------------------
def profile_trend(slope: float, change: float, share: float) -> str:
    """'rising' only when the least-squares slope, the mean E(H-1) - E(0) and the share of replans with
    E(H-1) > E(0) (above RISING_SHARE) all say so, 'falling' when none does, else 'mixed': a slope alone
    can be positive while most chunks end lower than they start (a dip in the middle tilts the fit)."""
    votes = [slope > 0, change > 0, share > RISING_SHARE]
    return "rising" if all(votes) else "falling" if not any(votes) else "mixed"


def profile_row(condition: str, task: str, phase: str, curves: np.ndarray) -> dict:
    """One profile from its replans' E(t) curves [replans, H]: the mean curve, its slope, the mean
    last-minus-first difference, the share of replans that end higher, and the trend they agree on."""
    mean = curves.mean(axis=0)
    slope = float(np.polyfit(np.arange(len(mean)), mean, 1)[0]) if len(mean) > 1 else 0.0
    change = float(np.mean(curves[:, -1] - curves[:, 0]))
    share = float(np.mean(curves[:, -1] > curves[:, 0]))
    return {
        "condition": condition,
        "task": task,
        "phase": phase,
        "replans": len(curves),
        "mean_entropy": [round(float(e), 3) for e in mean],
        "slope": slope,
        "change": change,
        "rises": share,
        "trend": profile_trend(slope, change, share),
    }


def entropy_profiles(a: Analysis) -> list[dict]:
    """The main AAC's E(t), t = 0..H-1 (each replan record's per-step entropy of its N samples), per
    (condition, task) and per gripper phase of the executed chunk (all replans first): AAC's premise is an
    entropy that rises along the chunk and near contact (`profile_row`)."""
    out = []
    if a.aac is None:
        return out
    for condition in a.conditions():
        for task in a.tasks(condition):
            recs = [r for _, r in a.records[(condition, task, a.aac)] if r.extra.get("entropy")]
            groups = [("all", recs)] + [(p, [r for r in recs if r.extra.get("phase") == p]) for p in PHASES]
            for phase, rows in groups:
                if rows:
                    curves = np.array([r.extra["entropy"] for r in rows], dtype=float)
                    out.append(profile_row(condition, task, phase, curves))
    return out


def suite_entropy_profiles(a: Analysis, groups: Mapping[str, Sequence[str]]) -> list[dict]:
    """`entropy_profiles` per suite (`groups` {suite: its tasks}): every replan of the main AAC on the
    suite's tasks pooled, all replans and per gripper phase, with the same three measures of a rise (the
    `task` field names the suite)."""
    out = []
    if a.aac is None:
        return out
    for condition in a.conditions():
        for suite, tasks in groups.items():
            recs = [r for t in tasks for _, r in a.records[(condition, t, a.aac)] if r.extra.get("entropy")]
            by_phase = [("all", recs)] + [(p, [r for r in recs if r.extra.get("phase") == p]) for p in PHASES]
            for phase, rows in by_phase:
                if rows:
                    curves = np.array([r.extra["entropy"] for r in rows], dtype=float)
                    out.append(profile_row(condition, suite, phase, curves))
    return out


# Caps ----------------------------------------------------------------------------------------------------
def part_caps(grid: Mapping | None) -> dict[str, dict[str, int]]:
    """Per grid part, the cap each task's jobs ran under: the grid's `horizons` with the part's over them
    (as vla.benchmark builds the jobs). Empty without a grid: an evaluation's records do not say."""
    if not grid:
        return {}
    base = grid.get("horizons") or {}
    return {name: {**base, **((p or {}).get("horizons") or {})} for name, p in grid["parts"].items()}


def near_cap_counts(a: Analysis, share: float = CENSORED_SHARE) -> list[dict]:
    """Per (condition, task, main strategy): the successes, and those in the last `share` of the cap the
    episode ran under (`vla.protocol.near_cap`), lengths counted as the cap counts them (`cap_steps`: a
    LIBERO episode's 10 wait steps, which its recorded length leaves out, included). Many there say the cap may cut longer successes off, which
    counts against the slower strategies. Cells whose cap the records do not name are left out."""
    caps = part_caps(a.run.grid)
    out = []
    for condition in a.conditions():
        for task in a.tasks(condition):
            for s in a.strategies():
                rows = [e for e in a.by[(condition, task, s)] if e.result.success]
                capped = [(e, c) for e in rows if (c := caps.get(e.block.part, {}).get(task))]
                if rows and len(capped) == len(rows):
                    out.append(near_cap_row(condition, task, s, capped, share))
    return out


def near_cap_row(
    condition: str, task: str, strategy: str, capped: Sequence[tuple[Episode, int]], share: float
) -> dict:
    """One cell of `near_cap_counts` from its successes and the cap each ran under."""
    return {
        "condition": condition,
        "task": task,
        "strategy": strategy,
        "caps": sorted({c for _, c in capped}),
        "successes": len(capped),
        "near_cap": sum(near_cap(cap_steps(e.result), c, share) for e, c in capped),
        "longest": max(cap_steps(e.result) for e, _ in capped),
    }
