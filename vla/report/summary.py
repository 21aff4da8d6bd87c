"""results.json (../shared/docs/benchmark-protocol.md): the machine-readable summary of a report, and the
two facts about a run both it and results.md state (which cells are short, which policies serve a suite)."""

from __future__ import annotations

from vla.report.analysis import Analysis, base_success
from vla.report.context import planned_cells, shortfall
from vla.report.hypotheses import Tests
from vla.report.sources import Run
from vla.report.suites import suite_rows


def incomplete_cells(run: Run, actual: dict) -> list[str]:
    """The tabled cells short of the episodes their parts plan ('condition/task: run of planned'): a run
    still in progress, or one whose jobs failed. Empty without a grid."""
    if run.grid is None:
        return []
    parts = run.parts if run.parts is not None else list(run.grid["parts"])
    return shortfall(
        planned_cells([run.grid["parts"][n] for n in parts], run.grid.get("ablation_groups", [])), actual
    )


def suite_groups(a: Analysis) -> dict[str, list[str]]:
    """The grid's policies that serve several tasks (a LIBERO suite each), tabled as groups."""
    groups = (a.run.grid or {}).get("policy_tasks") or {}
    return {g: list(tasks) for g, tasks in groups.items() if len(tasks) > 1}


def _pp(x: float | None) -> float | None:
    return None if x is None else round(100 * x, 2)


def results_json(a: Analysis, tests: Tests) -> dict:
    """docs/results.json (../shared/docs/benchmark-protocol.md): the registration and its deviations, the
    cells, the primary tests, and the secondary comparisons (Holm within that family)."""
    grid = a.run.grid or {}

    def entry(
        name: str, comparison: str, pairs: int, diff: float, low: float, high: float, p: float, test: str
    ):
        if not pairs:  # registered but not run on these cells: no numbers, never NaN in the JSON
            diff = low = high = p = None
        return {
            "name": name,
            "comparison": comparison,
            "pairs": pairs,
            "difference_pp": _pp(diff),
            "ci95_pp": [_pp(low), _pp(high)],
            "p": p,
            "test": test,
        }

    def tested(r) -> dict:  # a registered test, in its unit of inference (vla.report.hypotheses)
        return {
            **entry(r.name, r.comparison, r.pairs, r.difference, r.low, r.high, r.p, r.test),
            "unit": r.unit,
            "tasks": r.tasks,
            **({"p_method": r.method} if r.method else {}),
        }

    primary = [{**tested(r), "cells": r.cells} for r in tests.primary]
    restated = [
        {**tested(r), "label": r.label, **({"suite": r.suite, "p_holm": r.p_holm} if r.suite else {})}
        for r in (tests.alternate or []) + (tests.by_suite or [])
    ]
    secondary = [
        {
            **entry(
                f"{c.condition}: {c.first} - {c.second}",
                f"{c.first} - {c.second}",
                c.stats["n"],
                c.stats["difference"],
                c.stats["low"],
                c.stats["high"],
                c.stats["p"],
                "exact McNemar, pooled over the compared tasks",
            ),
            "unit": "pair",
            "tasks": len(c.stats["task_differences"]),
            "condition": c.condition,
            "p_holm": holm,
        }
        for c, holm in zip(tests.comparisons, tests.holm, strict=True)
    ]
    short = incomplete_cells(a.run, a.cell_sizes())
    groups = suite_groups(a)
    extra = {"suites": suite_rows(a, groups, grid.get("published"))} if groups else {}
    return {
        "preregistration": grid.get("registration"),
        "deviations": grid.get("deviations", []),
        "complete": not short,
        "incomplete_cells": short,
        "cells": base_success(a),
        "primary": primary,
        "secondary": restated + secondary,
        **extra,
    }
