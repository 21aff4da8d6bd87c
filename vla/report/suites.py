"""Success per policy group (a LIBERO suite: one policy serving ten tasks), beside a published row: the
numbers a reader holds against the paper's table, and whether its ordering (AAC >= best fixed h >= h = 16)
reproduced. Computed from `Analysis`; the grid names the groups (`policy_tasks`) and the published row
(`published`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vla.report.analysis import Analysis

BEST_FIXED = "best_fixed_pilot"


def _best_fixed_arm(tasks: Sequence[str], choices: Mapping) -> str | None:
    """The fixed arm the pilot chose for every task of a group (None when they differ or none was)."""
    arms = {(choices.get("best_fixed_h") or {}).get(t) for t in tasks}
    return arms.pop() if len(arms) == 1 else None


def _published_best_fixed(rates: Mapping[str, float]) -> tuple[str | None, float | None]:
    """The published best fixed arm: the highest of its fixed_h<N> rows (ties to the larger h), chosen on
    its own test episodes."""
    fixed = {k: v for k, v in rates.items() if k.startswith("fixed_h")}
    if not fixed:
        return None, None
    best = max(fixed, key=lambda k: (fixed[k], int(k[len("fixed_h") :])))
    return best, fixed[best]


ALL_SUITES = "all suites"


def _combined_rates(groups: Sequence[str], rates: Mapping) -> dict[str, float]:
    """The published rates of the arms every group has, averaged over the groups: the published row of
    the suites we ran, beside ours over the same suites ({} unless every group was published)."""
    tables = [rates.get(g) or {} for g in groups]
    if not all(tables):
        return {}
    return {
        arm: float(np.mean([t[arm] for t in tables])) for arm in tables[0] if all(arm in t for t in tables)
    }


def _group_rows(
    a: Analysis, condition: str, group: str, tasks: Sequence[str], paper: Mapping, choices: Mapping
) -> list[dict]:
    """One group's rows under `condition`: ours per arm (h = H, the pilot's best fixed h, then the rest),
    then the published best fixed h."""
    full = next((s for s, h in a.fixed_strategies().items() if h == a.horizon), None)
    best = _best_fixed_arm(tasks, choices)
    arms = list(dict.fromkeys(s for s in [full, best] if s))
    arms += [s for s in a.strategies() if s not in arms]
    rows = []
    for arm in arms:
        avg = a.average(condition, arm, tasks)
        if avg is None:
            continue
        kind = a.describe(arm).get("kind")
        roles = {"base": (arm == full, f"h = {a.horizon}"), "best": (arm == best, BEST_FIXED)}
        roles["aac"] = (arm == a.aac, "AAC")
        marks = [mark for mark, (hit, _) in roles.items() if hit]
        paper_arm = arm if arm in paper else "aac" if kind == "aac" and "aac" in paper else None
        rows.append(
            {
                "condition": condition,
                "group": group,
                "strategy": arm,
                "role": " and ".join(roles[mark][1] for mark in marks),
                "marks": marks,
                "episodes": sum(len(a.by[(condition, t, arm)]) for t in tasks),
                "tasks": sum(bool(a.by[(condition, t, arm)]) for t in tasks),
                "success": avg[0],
                "low": avg[1],
                "high": avg[2],
                "published": None if paper_arm is None else paper[paper_arm] / 100,
            }
        )
    name, rate = _published_best_fixed(paper)
    if name is not None:  # the published best fixed h, chosen on its own test episodes
        rows.append(
            {
                "condition": condition,
                "group": group,
                "strategy": f"published {name}",
                "role": "published best fixed h (post hoc)",
                "marks": ["published_best"],
                "published": rate / 100,
            }
        )
    return rows


def suite_rows(
    a: Analysis, groups: Mapping[str, Sequence[str]], published: Mapping | None = None
) -> list[dict]:
    """Per (condition, group, arm): task-averaged success with its seed-block bootstrap interval, the
    episodes and tasks behind it, and the published rate (under the published condition only, nominal
    unless it names another). Arms: h = H, the pilot-chosen best fixed h, every other main strategy; the
    published `aac` row is held against our AAC arms (the strategies of kind aac). `mark` says which row
    an ordering reads: base (h = H), best (the pilot's best fixed h), aac (the main AAC arm), published_best.
    With several groups, `ALL_SUITES` follows: ours over all their tasks (each task weighing the same)
    beside the published rates averaged over the same groups, since a paper's headline is an average."""
    choices = (a.run.grid or {}).get("choices") or {}
    published = published or {}
    rows = []
    for condition in a.conditions():
        same = condition == published.get("condition", "nominal")
        rates = (published.get("rates") or {}) if same else {}
        ran = {g: [t for t in tasks if t in a.tasks(condition)] for g, tasks in groups.items()}
        ran = {g: tasks for g, tasks in ran.items() if tasks}
        for group, tasks in ran.items():
            rows += _group_rows(a, condition, group, tasks, rates.get(group) or {}, choices)
        if len(ran) > 1:
            every = [t for tasks in ran.values() for t in tasks]
            rows += _group_rows(a, condition, ALL_SUITES, every, _combined_rates(list(ran), rates), choices)
    return rows


def ordering(rows: Sequence[dict], condition: str, group: str, column: str, horizon: int = 16) -> str | None:
    """'AAC >= best fixed >= h = H' of one group in `column` (success, or published with the published
    best fixed h): which held; None when a term is missing."""
    by = [r for r in rows if r["condition"] == condition and r["group"] == group]

    def marked(mark: str) -> dict | None:
        return next((r for r in by if mark in r["marks"] and r.get(column) is not None), None)

    best = marked("published_best") if column == "published" else marked("best")
    values = [None if r is None else r[column] for r in (marked("aac"), best, marked("base"))]
    if any(v is None for v in values):
        return None
    aac_v, best_v, full_v = values
    holds = [aac_v >= best_v, best_v >= full_v]
    text = f"AAC {100 * aac_v:.1f} {'>=' if holds[0] else '<'} best fixed {100 * best_v:.1f} "
    text += f"{'>=' if holds[1] else '<'} h{horizon} {100 * full_v:.1f}"
    return text + (" (holds)" if all(holds) else " (does not hold)")


def suite_table(rows: Sequence[dict], published: Mapping | None = None, horizon: int = 16) -> list[str]:
    if not rows:
        return []
    lines = [
        "| condition | suite | strategy | role | tasks | episodes | ours: success % [95% CI] | published % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ours = (
            "—"
            if "success" not in r
            else f"{100 * r['success']:.1f} [{100 * r['low']:.0f}, {100 * r['high']:.0f}]"
        )
        paper = "—" if r.get("published") is None else f"{100 * r['published']:.1f}"
        lines.append(
            f"| {r['condition']} | {r['group']} | {r['strategy']} | {r['role'] or '—'} | {r.get('tasks', '—')} | "
            f"{r.get('episodes', '—')} | {ours} | {paper} |"
        )
    lines.append("")
    for condition, group in dict.fromkeys((r["condition"], r["group"]) for r in rows):
        ours, theirs = (ordering(rows, condition, group, c, horizon) for c in ("success", "published"))
        if ours or theirs:
            lines.append(
                f"- {group} ({condition}): ours {ours or 'not measured'}; published {theirs or 'not given'}."
            )
    mean = (published or {}).get("average")
    if mean:
        lines.append(
            f"- The published average over its suites: {', '.join(f'{k} {v}' for k, v in mean.items())}."
        )
    return [*lines, ""]


def samples_points(a: Analysis, condition: str, tasks: Sequence[str]) -> list[dict]:
    """Per main strategy on `tasks`: samples drawn per episode (the inference budget) and success."""
    out = []
    for s in a.strategies():
        per_task = [[e.result.num_samples for e in a.by[(condition, t, s)]] for t in tasks]
        per_task = [v for v in per_task if v]
        avg = a.average(condition, s, tasks) if per_task else None
        if avg:  # samples averaged like success: over tasks, each task weighing the same
            out.append(
                {
                    "strategy": s,
                    "samples": float(np.mean([np.mean(v) for v in per_task])),
                    **dict(zip(("success", "low", "high"), avg)),
                }
            )
    return out
