"""The tests a report states: AAC against every other strategy (the secondary family, Holm within it)
and the registered primary tests on the held-out cells, with Holm over their per-cell tests.

A registered test has a unit of inference (the grid's `unit_of_inference`): `task` (the protocol's, for a
claim across tasks: the mean over tasks of each task's paired difference, a bootstrap over tasks stratified
by suite, an exact or Monte Carlo sign-flip over the task means) or `pair` (the default, so that a grid
registered before the setting keeps its test as registered: the mean over cells, pairs resampled within
cells, the sign-flip within cells). Each test is also stated in the other unit, as a secondary line named
so, and with suites, over each suite's tasks (secondary, Holm over that family)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vla.eval.stats import holm_bonferroni
from vla.eval.task_stats import TASK_BOOTSTRAP_DRAWS, sign_flip_test, task_bootstrap_ci
from vla.report.analysis import Analysis, Comparison

UNITS = ("pair", "task")  # a registered test's unit of inference (the grid's `unit_of_inference`)
PAIR_TEST = "stratified sign-flip"
TASK_TEST = "sign-flip over task means; bootstrap over tasks by suite"


def holm_adjusted(comparisons: Sequence[Comparison]) -> list[float]:
    """Holm-adjusted p over a family of comparisons (the order is kept)."""
    return holm_bonferroni([c.stats["p"] for c in comparisons]) if comparisons else []


@dataclass
class Tests:
    """Every test a report states, computed once for results.md and results.json alike."""

    comparisons: list[Comparison]  # the secondary family: AAC against every other strategy
    holm: list[float]  # Holm-adjusted p over that family, in its order
    against_best: dict[str, Comparison]  # per condition, the comparison a verdict rests on
    primary: list  # PrimaryResult of the registered primary tests, in the registered unit
    alternate: list = None  # the same tests in the other unit: secondary lines, not registered
    by_suite: list = None  # the same tests over each suite's tasks (task unit), Holm within this family


def run_tests(a: Analysis) -> Tests:
    comparisons, against_best = a.aac_comparisons()
    primary = primary_results(a)
    return Tests(
        comparisons,
        holm_adjusted(comparisons),
        against_best,
        primary,
        alternate_results(a, primary),
        suite_results(a),
    )


def unit_of_inference(grid: Mapping | None) -> str:
    """The grid's `unit_of_inference` (`pair` when it names none: a grid registered before the setting),
    refused with the allowed values when unknown."""
    unit = (grid or {}).get("unit_of_inference") or "pair"
    if unit not in UNITS:
        raise ValueError(f"grid.json unit_of_inference must be one of {list(UNITS)}, got {unit!r}")
    return unit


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
    test: str = PAIR_TEST
    unit: str = "pair"  # what the statistic averages and resamples: pairs within cells, or tasks
    tasks: int = 0  # the distinct tasks behind it
    label: str = "registered"  # registered, or which secondary line it is
    suite: str | None = None  # the suite whose tasks it is over (None: every tabled task)
    method: str = ""  # how p was computed, where the test leaves a choice (exact or Monte Carlo)
    p_holm: float | None = None  # Holm over its family, for a secondary line that has one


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
    seed set (the main run's, or with report_seed_set=confirm the confirmatory run's), in the grid's unit
    of inference (`pair_level` or `task_level`); per cell, its paired difference with its interval and
    exact McNemar, Holm over the distinct per-cell tests (`holm_over_cells`)."""
    grid = a.run.grid or {}
    main_parts = held_out_parts(a)
    if not main_parts:  # a pilot (or a grid without seed sets) tests nothing it registered
        return []
    unit = unit_of_inference(grid)
    out = []
    for spec in grid.get("primary") or []:
        pooled = pair_level(a, spec, main_parts)
        if unit == "task" and pooled.pairs:
            task = task_level(a, spec, main_parts)
            pooled = dataclasses.replace(task, cells=pooled.cells)
        out.append(pooled)
    holm_over_cells(out)
    return out


def pair_level(a: Analysis, spec: Mapping, main_parts: set[str]) -> PrimaryResult:
    """A registered test with pairs as its unit: the mean over its cells of each cell's paired difference
    (each cell weighing the same), the bootstrap of pairs within cells and the sign-flip within cells;
    per cell, its seed-block interval and exact McNemar."""
    from vla.eval.stats import bootstrap_ci, stratified_sign_flip

    grid = a.run.grid or {}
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
        return PrimaryResult(spec["name"], spec["comparison"], [], 0, *[float("nan")] * 4)
    low, high = bootstrap_ci(diffs)  # resamples pairs within each cell, cells held fixed
    return PrimaryResult(
        spec["name"],
        spec["comparison"],
        cells,
        sum(map(len, diffs)),
        float(np.mean([np.mean(d) for d in diffs])),
        low,
        high,
        stratified_sign_flip(diffs),
        tasks=len({c["task"] for c in cells}),
    )


def task_level(
    a: Analysis,
    spec: Mapping,
    main_parts: set[str],
    tasks: Sequence[str] | None = None,
    suite: str | None = None,
) -> PrimaryResult:
    """A registered comparison with tasks as its unit (on `tasks` only, when given): each task's paired
    differences over all its states, training seeds and conditions averaged first, then the mean over tasks
    (each weighing the same), a bootstrap over tasks stratified by suite (`TASK_BOOTSTRAP_DRAWS`, seeded)
    and a sign-flip over the task means (`sign_flip_test`: exact up to 20 tasks)."""
    first, _, second = (s.strip() for s in spec["comparison"].partition(" - "))
    choices = (a.run.grid or {}).get("choices") or {}
    rows = []
    names = tasks or list(dict.fromkeys(t for c in a.conditions() for t in a.tasks(c)))
    for task in names:
        other = resolve_second(second, task, choices)
        diffs = [
            d
            for condition in a.conditions()
            for block in a.paired_diffs(condition, first, other, task, parts=main_parts).values()
            for d in block
        ]
        if diffs:
            rows.append(
                {"task": task, "second": other, "pairs": len(diffs), "difference": float(np.mean(diffs))}
            )
    name, comparison = spec["name"], spec["comparison"]
    if not rows:
        return PrimaryResult(name, comparison, [], 0, *[float("nan")] * 4, TASK_TEST, "task", suite=suite)
    values = [r["difference"] for r in rows]
    low, high = task_bootstrap_ci(values, [a.suite_of(r["task"]) for r in rows])
    p, method = sign_flip_test(values)
    pairs = sum(r["pairs"] for r in rows)
    return PrimaryResult(
        name,
        comparison,
        rows,
        pairs,
        float(np.mean(values)),
        low,
        high,
        p,
        TASK_TEST,
        "task",
        len(rows),
        suite=suite,
        method=f"{method}; {TASK_BOOTSTRAP_DRAWS} bootstrap draws",
    )


def alternate_results(a: Analysis, primary: Sequence[PrimaryResult]) -> list[PrimaryResult]:
    """Each registered test in the unit it was not registered in: the task-level line of a test
    registered over pairs ("task-level, not registered"), the pooled per-pair line of one registered over
    tasks ("per pair, secondary"). Secondary lines, so that a reader sees both."""
    grid = a.run.grid or {}
    main_parts = held_out_parts(a)
    if not primary or not main_parts:
        return []
    out = []
    for spec, registered in zip(grid.get("primary") or [], primary, strict=True):
        if not registered.pairs:
            continue
        if registered.unit == "pair":
            line = dataclasses.replace(task_level(a, spec, main_parts), label="task-level, not registered")
        else:
            line = dataclasses.replace(pair_level(a, spec, main_parts), cells=[], label="per pair, secondary")
        out.append(line)
    return out


def suite_results(a: Analysis) -> list[PrimaryResult]:
    """Each registered test over each suite's tasks (task unit; grids with several suites only): secondary,
    with Holm over this family (every test in every suite)."""
    grid = a.run.grid or {}
    main_parts = held_out_parts(a)
    suites = {g: t for g, t in (grid.get("policy_tasks") or {}).items() if len(t) > 1}
    if not main_parts or len(suites) < 2:
        return []
    out = []
    for spec in grid.get("primary") or []:
        for suite, tasks in suites.items():
            line = task_level(a, spec, main_parts, tasks, suite)
            if line.pairs:
                out.append(dataclasses.replace(line, label=f"task-level over {suite}, secondary"))
    for line, adjusted in zip(out, holm_bonferroni([r.p for r in out]), strict=True):
        line.p_holm = adjusted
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
