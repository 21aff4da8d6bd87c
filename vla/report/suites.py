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


def _row(
    a: Analysis,
    condition: str,
    group: str,
    strategy: str,
    marks: dict[str, bool],
    arms: Mapping[str, str],
    avg: tuple[float, float, float],
    published: float | None,
    groups: Mapping[str, Sequence[str]] | None = None,
) -> dict:
    """One of our rows: `arms` {task: the arm run there} (one arm, or each suite's own), the roles it has
    among `marks` (base, best, aac); `groups` {suite: its tasks} when the row averages several suites,
    each weighing the same (its value per seed block likewise)."""
    names = {"base": f"h = {a.horizon}", "best": BEST_FIXED, "aac": "AAC"}
    hits = [m for m, hit in marks.items() if hit]
    return {
        "condition": condition,
        "group": group,
        "strategy": strategy,
        "role": " and ".join(names[m] for m in hits),
        "marks": hits,
        "episodes": sum(len(a.by[(condition, t, arm)]) for t, arm in arms.items()),
        "tasks": sum(bool(a.by[(condition, t, arm)]) for t, arm in arms.items()),
        "success": avg[0],
        "low": avg[1],
        "high": avg[2],
        "by_block": _block_values(a, condition, arms, groups or {group: list(arms)}),
        "published": published,
    }


def _block_values(
    a: Analysis, condition: str, arms: Mapping[str, str], groups: Mapping[str, Sequence[str]]
) -> dict[str, float]:
    """Per seed block ('T0/N0'), the mean over `groups` of each group's mean over its tasks of the task's arm
    success within that block: the values a table gives beside an interval that two blocks cannot carry."""
    found = sorted({e.block.seeds for t, arm in arms.items() for e in a.by[(condition, t, arm)]})
    out = {}
    for seeds in found:
        means = []
        for tasks in groups.values():
            rates = [
                np.mean(rows)
                for t in tasks
                if (
                    rows := [
                        e.result.success for e in a.by[(condition, t, arms[t])] if e.block.seeds == seeds
                    ]
                )
            ]
            if rates:
                means.append(np.mean(rates))
        if len(means) == len(groups):
            out[f"T{seeds[0]}/N{seeds[1]}"] = float(np.mean(means))
    return out


def _paper_rate(a: Analysis, arm: str, paper: Mapping) -> float | None:
    """The published rate held against `arm`: its own row, or the paper's aac row for an AAC arm."""
    kind = a.describe(arm).get("kind")
    paper_arm = arm if arm in paper else "aac" if kind == "aac" and "aac" in paper else None
    return None if paper_arm is None else paper[paper_arm] / 100


def _published_best_row(condition: str, group: str, paper: Mapping) -> list[dict]:
    """The published best fixed h, chosen on its own test episodes ([] without fixed rows)."""
    name, rate = _published_best_fixed(paper)
    if name is None:
        return []
    return [
        {
            "condition": condition,
            "group": group,
            "strategy": f"published {name}",
            "role": "published best fixed h (post hoc)",
            "marks": ["published_best"],
            "published": rate / 100,
        }
    ]


def _arm_order(a: Analysis, first: Sequence[str | None]) -> list[str]:
    """h = H and the pilot's best fixed h first, then every other main strategy."""
    arms = list(dict.fromkeys(s for s in first if s))
    return arms + [s for s in a.strategies() if s not in arms]


def _group_rows(
    a: Analysis, condition: str, group: str, tasks: Sequence[str], paper: Mapping, choices: Mapping
) -> list[dict]:
    """One group's rows under `condition`: ours per arm, then the published best fixed h."""
    full = a.base
    best = _best_fixed_arm(tasks, choices)
    rows = []
    for arm in _arm_order(a, [full, best]):
        avg = a.average(condition, arm, tasks, over_tasks=True)
        if avg is not None:
            marks = {"base": arm == full, "best": arm == best, "aac": arm == a.aac}
            arms = dict.fromkeys(tasks, arm)
            rows.append(_row(a, condition, group, arm, marks, arms, avg, _paper_rate(a, arm, paper)))
    return rows + _published_best_row(condition, group, paper)


def _all_suites_rows(
    a: Analysis, condition: str, ran: Mapping[str, Sequence[str]], paper: Mapping, choices: Mapping
) -> list[dict]:
    """The `ALL_SUITES` rows: per arm that ran in every suite, the mean of the suites' means (each suite
    weighing the same, as the published average does), suites bootstrapped independently
    (`Analysis.average_of_groups`). The pilot's best fixed h is each suite's own choice: one arm's row
    where the suites agree, else a row of its own."""
    full = a.base
    best = {g: _best_fixed_arm(tasks, choices) for g, tasks in ran.items()}
    agreed = next(iter(best.values())) if len(set(best.values())) == 1 else None
    rows = []
    for arm in _arm_order(a, [full, agreed]):
        avg = a.average_of_groups(condition, {g: (arm, tasks) for g, tasks in ran.items()})
        if avg is not None:  # an arm some suite did not run has no all-suites row
            marks = {"base": arm == full, "best": arm == agreed, "aac": arm == a.aac}
            arms = {t: arm for tasks in ran.values() for t in tasks}
            paper_rate = _paper_rate(a, arm, paper)
            rows.append(_row(a, condition, ALL_SUITES, arm, marks, arms, avg, paper_rate, ran))
    if agreed is None and all(best.values()):  # each suite's own best fixed h, averaged
        avg = a.average_of_groups(condition, {g: (best[g], tasks) for g, tasks in ran.items()})
        if avg is not None:
            label = f"{BEST_FIXED} ({', '.join(f'{g} {arm}' for g, arm in best.items())})"
            arms = {t: best[g] for g, tasks in ran.items() for t in tasks}
            rows.insert(
                int(bool(rows) and "base" in rows[0]["marks"]),
                _row(a, condition, ALL_SUITES, label, {"best": True}, arms, avg, None, ran),
            )
    return rows + _published_best_row(condition, ALL_SUITES, paper)


def suite_rows(
    a: Analysis, groups: Mapping[str, Sequence[str]], published: Mapping | None = None
) -> list[dict]:
    """Per (condition, group, arm): task-averaged success with its bootstrap interval over the group's
    tasks (`Analysis.average(over_tasks=True)`) and its value per seed block, the
    episodes and tasks behind it, and the published rate (under the published condition only, nominal
    unless it names another). Arms: h = H, the pilot-chosen best fixed h, every other main strategy; the
    published `aac` row is held against our AAC arms (the strategies of kind aac). `mark` says which row
    an ordering reads: base (h = H), best (the pilot's best fixed h), aac (the main AAC arm), published_best.
    With several groups, `ALL_SUITES` follows: ours, the mean of the groups' means (each group weighing
    the same), beside the published rates averaged over the same groups, since a paper's headline is an
    average over its suites."""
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
            rows += _all_suites_rows(a, condition, ran, _combined_rates(list(ran), rates), choices)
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
        "| condition | suite | strategy | role | tasks | episodes | ours: success % [95% CI] "
        "| ours per seed block | published % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ours = (
            "—"
            if "success" not in r
            else f"{100 * r['success']:.1f} [{100 * r['low']:.0f}, {100 * r['high']:.0f}]"
        )
        blocks = ", ".join(f"{k} {100 * v:.1f}" for k, v in (r.get("by_block") or {}).items()) or "—"
        paper = "—" if r.get("published") is None else f"{100 * r['published']:.1f}"
        lines.append(
            f"| {r['condition']} | {r['group']} | {r['strategy']} | {r['role'] or '—'} | {r.get('tasks', '—')} | "
            f"{r.get('episodes', '—')} | {ours} | {blocks} | {paper} |"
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


def samples_points(a: Analysis, condition: str, tasks: Sequence[str], over_tasks: bool = False) -> list[dict]:
    """Per main strategy on `tasks`: samples drawn per episode (the inference budget) and success, its
    interval over tasks with `over_tasks` (a suite's, as the suite table has it)."""
    out = []
    for s in a.strategies():
        per_task = [[e.result.num_samples for e in a.by[(condition, t, s)]] for t in tasks]
        per_task = [v for v in per_task if v]
        avg = a.average(condition, s, tasks, over_tasks=over_tasks) if per_task else None
        if avg:  # samples averaged like success: over tasks, each task weighing the same
            out.append(
                {
                    "strategy": s,
                    "samples": float(np.mean([np.mean(v) for v in per_task])),
                    **dict(zip(("success", "low", "high"), avg)),
                }
            )
    return out
