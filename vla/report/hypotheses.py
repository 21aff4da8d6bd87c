"""The tests a report states: AAC against every other strategy (the secondary family, Holm within it)
and the registered primary tests on the held-out cells, with Holm over their per-cell tests."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vla.eval.stats import holm_bonferroni
from vla.report.analysis import Analysis, Comparison


def holm_adjusted(comparisons: Sequence[Comparison]) -> list[float]:
    """Holm-adjusted p over a family of comparisons (the order is kept)."""
    return holm_bonferroni([c.stats["p"] for c in comparisons]) if comparisons else []


@dataclass
class Tests:
    """Every test a report states, computed once for results.md and results.json alike."""

    comparisons: list[Comparison]  # the secondary family: AAC against every other strategy
    holm: list[float]  # Holm-adjusted p over that family, in its order
    against_best: dict[str, Comparison]  # per condition, the comparison a verdict rests on
    primary: list  # PrimaryResult of the registered primary tests


def run_tests(a: Analysis) -> Tests:
    comparisons, against_best = a.aac_comparisons()
    return Tests(comparisons, holm_adjusted(comparisons), against_best, primary_results(a))


@dataclass
class PrimaryResult:
    """A registered comparison `first - second` over the main cells: per cell and averaged over the cells."""

    name: str
    comparison: str
    # each cell: {task, condition, train_seed (None: seeds pooled), second, pairs, difference, low, high, p,
    # p_holm}
    cells: list[dict]
    pairs: int
    difference: float
    low: float
    high: float
    p: float
    test: str = "stratified sign-flip"


def resolve_second(second: str, task: str, choices: dict) -> str | None:
    """`best_fixed_pilot` is the fixed h chosen per task on the pilot states (grid.json's choices)."""
    if second == "best_fixed_pilot":
        return (choices.get("best_fixed_h") or {}).get(task)
    return second


def held_out_parts(a: Analysis) -> set[str]:
    """The tabled parts on a held-out seed set (main or confirm): what registered tests may read."""
    from vla.protocol import HELD_OUT_SEED_SETS

    parts = (a.run.grid or {}).get("parts") or {}
    tabled = a.run.parts if a.run.parts is not None else list(parts)
    return {n for n in tabled if (parts.get(n) or {}).get("seed_set") in HELD_OUT_SEED_SETS}


def primary_results(a: Analysis) -> list[PrimaryResult]:
    """The registered primary tests (grid.json's `primary`), on the cells of the tabled parts of a held-out
    seed set (the main run's, or with report_seed_set=confirm the confirmatory run's):
    per-cell paired differences with seed-block intervals and exact McNemar, the mean of the cells'
    differences (each cell weighs the same) with its within-cell bootstrap interval and the sign-flip test
    stratified by cell."""
    from vla.eval.stats import bootstrap_ci, stratified_sign_flip

    grid = a.run.grid or {}
    main_parts = held_out_parts(a)
    if not main_parts:  # a pilot (or a grid without seed sets) tests nothing it registered
        return []
    out = []
    for spec in grid.get("primary") or []:
        first, _, second = (s.strip() for s in spec["comparison"].partition(" - "))
        split = per_train_seed(spec)  # `cells: task_seed`: one cell per (task, training seed)
        cells, diffs = [], []
        for condition in a.conditions():
            for task in a.tasks(condition):
                other = resolve_second(second, task, grid.get("choices") or {})
                rows_a = a.by[(condition, task, first)]
                seeds = sorted({e.block.train_seed for e in rows_a if e.block.part in main_parts})
                for seed in seeds if split else [None]:
                    cell = a.pairs(condition, first, other, [task], train_seed=seed, parts=main_parts)
                    if not cell["n"]:
                        continue
                    cells.append(
                        {
                            "task": task,
                            "condition": condition,
                            "train_seed": seed,
                            "second": other,
                            "pairs": cell["n"],
                            "difference": cell["difference"],
                            "low": cell["low"],
                            "high": cell["high"],
                            "p": cell["p"],
                        }
                    )
                    diffs.append(cell["diffs"])
        if not diffs:  # registered, but no tabled cell ran both arms: said, never silently left out
            out.append(PrimaryResult(spec["name"], spec["comparison"], [], 0, *[float("nan")] * 4))
            continue
        low, high = bootstrap_ci(diffs)  # resamples pairs within each cell, cells held fixed
        out.append(
            PrimaryResult(
                spec["name"],
                spec["comparison"],
                cells,
                sum(map(len, diffs)),
                float(np.mean([np.mean(d) for d in diffs])),
                low,
                high,
                stratified_sign_flip(diffs),
            )
        )
    holm_over_cells(out)
    return out


# A registered primary test's cells (`primary[i].cells`): the strata its sign-flip test and per-cell tests use
PRIMARY_CELLS = {"task": "one cell per task", "task_seed": "one cell per task and training seed"}


def check_primary_cells(spec: Mapping) -> str:
    """A primary test's `cells` (default task), refused with the allowed values when unknown."""
    cells = spec.get("cells", "task")
    if cells not in PRIMARY_CELLS:
        raise ValueError(
            f"primary test {spec.get('name')}: cells must be one of {sorted(PRIMARY_CELLS)}, got {cells!r}"
        )
    return cells


def per_train_seed(spec: Mapping) -> bool:
    """A registered test's cells: `task` (default; training seeds pooled within a task) or `task_seed`
    (one cell per task and training seed)."""
    return check_primary_cells(spec) == "task_seed"


def cell_label(cell: dict) -> str:
    seed = cell.get("train_seed")
    return f"{cell['task']} / {cell['condition']}" + ("" if seed is None else f" / T{seed}")


def _cell_key(result: PrimaryResult, cell: dict) -> tuple:
    """What makes a per-cell test distinct: (first, second, task, condition, training seed or None)."""
    first = result.comparison.partition(" - ")[0].strip()
    return (first, cell["second"], cell["task"], cell["condition"], cell.get("train_seed"))


def cell_tests(results: Sequence[PrimaryResult]) -> dict[tuple, float]:
    """The distinct per-cell tests of the registered tests (`_cell_key`) -> exact McNemar p: a cell where
    two registered tests compare the same arms (h = 16 is the best fixed h) is one test, not two."""
    out: dict[tuple, float] = {}
    for r in results:
        for c in r.cells:
            out.setdefault(_cell_key(r, c), c["p"])
    return out


def holm_over_cells(results: Sequence[PrimaryResult]) -> None:
    """Each cell's `p_holm`: Holm over every distinct per-cell test of the registered tests (`cell_tests`),
    since a reader quotes cells from all of them; only the cell means were registered as primary."""
    tests = cell_tests(results)
    adjusted = dict(zip(tests, holm_bonferroni(list(tests.values())), strict=True))
    for r in results:
        for c in r.cells:
            c["p_holm"] = adjusted[_cell_key(r, c)]
