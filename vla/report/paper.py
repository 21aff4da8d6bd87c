"""Our LIBERO suites beside the AAC paper's Table 1: per arm we ran, our success per suite (Spatial, Long,
Object, Goal) and their average next to the paper's; per suite, whether the paper's ordering AAC >= best
fixed h >= h = 16 reproduced; successes per 1000 model samples for every arm. Rows computed here from
`Analysis`, rendered by `paper_tables`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from vla.report.analysis import Analysis

PAPER_SOURCE = (
    "the AAC paper's Table 1, LIBERO columns (../shared/paper/adaptive-action-chunking.tex; GR00T N1.5, "
    "all four suites trained jointly, 50 rollouts per task)"
)
# our suite names -> the paper's column names, in the paper's order
PAPER_SUITES = {
    "libero_spatial": "Spatial",
    "libero_10": "Long",
    "libero_object": "Object",
    "libero_goal": "Goal",
}
PAPER_TABLE_1 = {  # success %, per suite and arm (../shared/docs/reference-facts.md)
    "libero_spatial": {
        "fixed_h16": 93.6,
        "fixed_h2": 93.6,
        "fixed_h4": 94.0,
        "fixed_h8": 92.0,
        "fixed_h12": 93.0,
        "aac": 94.4,
    },
    "libero_10": {
        "fixed_h16": 88.8,
        "fixed_h2": 81.8,
        "fixed_h4": 85.8,
        "fixed_h8": 93.4,
        "fixed_h12": 91.0,
        "aac": 92.8,
    },
    "libero_object": {
        "fixed_h16": 97.2,
        "fixed_h2": 93.6,
        "fixed_h4": 95.4,
        "fixed_h8": 97.8,
        "fixed_h12": 97.6,
        "aac": 98.6,
    },
    "libero_goal": {
        "fixed_h16": 96.8,
        "fixed_h2": 91.6,
        "fixed_h4": 95.2,
        "fixed_h8": 95.4,
        "fixed_h12": 95.2,
        "aac": 94.2,
    },
}
PAPER_AVERAGE = {
    "fixed_h16": 94.1,
    "fixed_h2": 90.2,
    "fixed_h4": 92.6,
    "fixed_h8": 94.7,
    "fixed_h12": 94.2,
    "aac": 95.0,
}


def is_libero_suites(groups: Mapping[str, Sequence[str]]) -> bool:
    """Whether a grid's suites are LIBERO's (the paper's table is then set beside them)."""
    return bool(groups) and set(groups) <= set(PAPER_SUITES)


def paper_arm(a: Analysis, strategy: str) -> str | None:
    """The paper's row for one of our arms: the same fixed h, or its AAC for an arm of kind aac."""
    kind = a.describe(strategy).get("kind")
    if kind == "aac":
        return "aac"
    return strategy if strategy in PAPER_AVERAGE else None


def _suite_rate(a: Analysis, condition: str, strategy: str, tasks: Sequence[str]) -> float | None:
    """The mean over `tasks` of the strategy's success (None unless every task ran it)."""
    rates = [a.rate(condition, t, strategy) for t in tasks]
    return None if any(r is None for r in rates) else float(np.mean(rates))


def paper_rows(a: Analysis, condition: str, groups: Mapping[str, Sequence[str]]) -> list[dict]:
    """Per main arm: ours per suite (None where not run), ours averaged over the suites we ran (each suite
    weighing the same; None unless the arm ran in all of them), the paper's per suite, and the paper's
    average over the same suites."""
    ran = [s for s in PAPER_SUITES if s in groups]
    out = []
    for strategy in a.strategies():
        ours = {
            s: _suite_rate(a, condition, strategy, groups[s]) if s in groups else None for s in PAPER_SUITES
        }
        arm = paper_arm(a, strategy)
        paper = {s: (PAPER_TABLE_1[s].get(arm) if arm else None) for s in PAPER_SUITES}
        mine = [ours[s] for s in ran]
        theirs = [paper[s] for s in ran]
        out.append(
            {
                "strategy": strategy,
                "paper_arm": arm,
                "ours": ours,
                "paper": paper,
                "ours_average": None if any(v is None for v in mine) else float(np.mean(mine)),
                "paper_average": None if any(v is None for v in theirs) else float(np.mean(theirs)),
            }
        )
    return out


def _pct(value: float | None, scale: float = 100.0) -> str:
    return "—" if value is None else f"{scale * value:.1f}"


def paper_table(rows: Sequence[dict], groups: Mapping[str, Sequence[str]]) -> list[str]:
    """Ours beside the paper per suite, then the averages over the suites we ran."""
    ran = [PAPER_SUITES[s] for s in PAPER_SUITES if s in groups]
    heads = [f"{name}: ours | {name}: paper" for name in PAPER_SUITES.values()]
    lines = [
        "| strategy (paper's row) | " + " | ".join(heads) + " | average: ours | average: paper |",
        "|---" * (2 * len(PAPER_SUITES) + 3) + "|",
    ]
    for r in rows:
        cells = [f"{_pct(r['ours'][s])} | {_pct(r['paper'][s], 1.0)}" for s in PAPER_SUITES]
        lines.append(
            f"| {r['strategy']} ({r['paper_arm'] or '—'}) | "
            + " | ".join(cells)
            + f" | {_pct(r['ours_average'])} | {_pct(r['paper_average'], 1.0)} |"
        )
    mean = ", ".join(f"{k} {v}" for k, v in PAPER_AVERAGE.items())
    return [
        *lines,
        "",
        f"The averages are over the suites run here ({', '.join(ran)}), each suite weighing the same, ours and "
        f"the paper's alike; the paper's own average over its four suites: {mean}.",
        "",
    ]


def _holds(aac: float, best: float, base: float) -> tuple[bool, str]:
    """Whether AAC >= best fixed >= h16 holds, and the chain written out."""
    first, second = aac >= best, best >= base
    text = f"AAC {aac:.1f} {'>=' if first else '<'} best fixed {best:.1f} {'>=' if second else '<'} h16 {base:.1f}"
    return first and second, text


def paper_ordering(suite: str) -> tuple[bool, str]:
    """The paper's own ordering in a suite, its best fixed h chosen on its own test episodes."""
    table = PAPER_TABLE_1[suite]
    fixed = {k: v for k, v in table.items() if k.startswith("fixed_h")}
    best = max(fixed, key=lambda k: (fixed[k], int(k[len("fixed_h") :])))
    holds, text = _holds(table["aac"], fixed[best], table["fixed_h16"])
    return holds, f"{text} ({best})"


def orderings(a: Analysis, condition: str, groups: Mapping[str, Sequence[str]]) -> list[str]:
    """Per paper suite: our ordering (AAC, the pilot's best fixed h for the suite, h = H) and the paper's,
    and whether ours reproduced it."""
    choices = ((a.run.grid or {}).get("choices") or {}).get("best_fixed_h") or {}
    lines = []
    for suite, name in PAPER_SUITES.items():
        theirs, their_text = paper_ordering(suite)
        paper = f"paper {their_text} ({'holds' if theirs else 'does not hold'})"
        tasks = groups.get(suite)
        best = {choices.get(t) for t in tasks or []}
        arms = (a.aac, best.pop() if len(best) == 1 else None, a.base)
        values = [_suite_rate(a, condition, s, tasks) if s and tasks else None for s in arms]
        if None in values:
            lines.append(f"- {name} ({suite}): not run here (or an arm missing); {paper}.")
            continue
        ours, our_text = _holds(*(100 * v for v in values))
        verdict = (
            "reproduced"
            if ours and theirs
            else "not reproduced"
            if theirs
            else ("holds here, not in the paper" if ours else "does not hold here either")
        )
        lines.append(
            f"- {name} ({suite}): ours {our_text} with {arms[1]} ({'holds' if ours else 'does not hold'}); "
            f"{paper}: **{verdict}**."
        )
    return [*lines, ""]


def per_sample_rows(a: Analysis, condition: str, groups: Mapping[str, Sequence[str]]) -> list[dict]:
    """Per main arm: success averaged over the suites we ran, samples drawn per episode, and successes per
    1000 model samples per suite (the suite's successes over the samples its episodes drew) and over the
    suites (their mean, each suite weighing the same)."""
    out = []
    for strategy in a.strategies():
        per_suite, rates, samples = {}, [], []
        for suite in PAPER_SUITES:
            rows = [e.result for t in groups.get(suite, []) for e in a.by[(condition, t, strategy)]]
            drawn = sum(r.num_samples for r in rows)
            per_suite[suite] = 1000 * sum(r.success for r in rows) / drawn if drawn else None
            if rows and suite in groups:
                rates.append(_suite_rate(a, condition, strategy, groups[suite]))
                samples.append(np.mean([r.num_samples for r in rows]))
        ran = [per_suite[s] for s in PAPER_SUITES if s in groups]
        complete = bool(ran) and None not in ran and None not in rates
        out.append(
            {
                "strategy": strategy,
                "success": float(np.mean(rates)) if complete else None,
                "samples_per_episode": float(np.mean(samples)) if complete else None,
                "per_1000": per_suite,
                "per_1000_average": float(np.mean(ran)) if complete else None,
            }
        )
    return out


def per_sample_table(rows: Sequence[dict]) -> list[str]:
    heads = " | ".join(PAPER_SUITES.values())
    lines = [
        f"| strategy | success % (suites run) | samples per episode | per 1000 samples: {heads} | over the suites run |",
        "|---" * (len(PAPER_SUITES) + 4) + "|",
    ]
    for r in rows:
        cells = " | ".join(_pct(r["per_1000"][s], 1.0) for s in PAPER_SUITES)
        samples = "—" if r["samples_per_episode"] is None else f"{r['samples_per_episode']:.0f}"
        lines.append(
            f"| {r['strategy']} | {_pct(r['success'])} | {samples} | {cells} | {_pct(r['per_1000_average'], 1.0)} |"
        )
    return [*lines, ""]


PAPER_NOTE = (
    "Every arm run here beside {source}, per suite: ours is the mean over the suite's tasks of each task's "
    "success (training seeds pooled), the paper's the published cell, on the arm it names (AAC arms against "
    "its AAC; ensembling, EMA and BID have no row there). The paper trained one pixel policy on all four "
    "suites; ours is described in the suite table's note."
)
ORDERING_NOTE = (
    "The paper's ordering per suite, AAC >= best fixed h >= h = 16: ours with the fixed h the pilot chose for "
    "the suite (on pilot states), the paper's with the best of its fixed rows (on its own test episodes)."
)
PER_SAMPLE_NOTE = (
    "Success for the inference it costs: successes per 1000 model samples, a suite's successes over the "
    "samples its episodes drew (each replan draws the strategy's N samples), beside each arm's success and "
    "samples per episode."
)


def paper_section(a: Analysis, groups: Mapping[str, Sequence[str]]) -> list[str]:
    """The three tables above for every condition, or nothing when the suites are not LIBERO's."""
    if not is_libero_suites(groups):
        return []
    lines = ["## Per suite, beside the paper's Table 1", "", PAPER_NOTE.format(source=PAPER_SOURCE), ""]
    for condition in a.conditions():
        if not a.tasks(condition):
            continue
        ran = {s: [t for t in tasks if t in a.tasks(condition)] for s, tasks in groups.items()}
        ran = {s: tasks for s, tasks in ran.items() if tasks}
        lines += [f"Condition `{condition}`:", "", *paper_table(paper_rows(a, condition, ran), ran)]
        lines += [ORDERING_NOTE, "", *orderings(a, condition, ran)]
        lines += [PER_SAMPLE_NOTE, "", *per_sample_table(per_sample_rows(a, condition, ran))]
    return lines
