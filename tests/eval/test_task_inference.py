"""Inference over tasks in a report (../shared/docs/benchmark-protocol.md, "The unit of inference is the
task"): a grid's registered tests in their unit, the other unit as a secondary line, per suite with Holm,
and intervals that never rest on two seed blocks."""

from __future__ import annotations

import numpy as np
import pytest

from vla.report.analysis import Analysis
from vla.report.blocks import block_values, interval_kind
from vla.report.sources import Block, Episode, Run
from vla.types import EpisodeResult

STRATEGIES = {
    "fixed_h16": {"role": "main", "kind": "fixed", "h": 16, "num_samples": 1},
    "aac": {"role": "main", "kind": "aac", "num_samples": 20, "alpha": 3.0, "execute": "first"},
}


def opposite_run(effects: dict[str, dict[str, int]], states: int = 50, unit: str | None = None) -> Run:
    """Two training seeds on the same `states` official states per task; effects[suite][task] = the pairs
    per seed where AAC alone succeeds (positive) or fixed_h16 alone does (negative), every other pair a
    success of both."""
    episodes = []
    for tasks in effects.values():
        for task, gain in tasks.items():
            for seed in (0, 1):
                block = Block("main", "nominal", seed, 0)
                for i in range(states):
                    aac_ok, base_ok = (i >= -gain, True) if gain < 0 else (True, i >= gain)
                    for s, ok in (("aac", aac_ok), ("fixed_h16", base_ok)):
                        episodes.append(Episode(block, EpisodeResult(task, s, i, -1 - i, ok, 100, 10, 10)))
    main = {
        "seed_set": "main",
        "strategies": ["fixed", "aac"],
        "tasks": [t for tasks in effects.values() for t in tasks],
        "conditions": ["nominal"],
        "train_seeds": [0, 1],
        "noise_seeds": [0],
        "episodes": states,
    }
    grid = {
        "parts": {"main": main},
        "policy_tasks": {suite: list(tasks) for suite, tasks in effects.items()},
        "primary": [{"name": "P1", "comparison": "aac - fixed_h16", "cells": "task_seed"}],
    }
    if unit is not None:
        grid["unit_of_inference"] = unit
    return Run(episodes, {}, STRATEGIES, 16, grid=grid, parts=["main"])


# 10 tasks: six gain 15 of 50 pairs per seed (+30 pp), four lose 12 (-24 pp); +8.4 pp over 1000 pairs
MIXED = {suite: {f"{suite}-{i}": g for i, g in enumerate([15, 15, 15, -12, -12])} for suite in ("a", "b")}
# the same tasks, each suite's all one way: the suites disagree
OPPOSITE = {
    "up": {f"up-{i}": 15 for i in range(6)},
    "down": {f"down-{i}": -12 for i in range(4)},
}


def test_a_pooled_test_of_opposite_task_effects_is_significant_and_the_task_level_one_is_not() -> None:
    from vla.report.hypotheses import run_tests

    tests = run_tests(Analysis(opposite_run(MIXED)))
    (registered,), (task,) = tests.primary, tests.alternate
    assert registered.unit == "pair" and registered.label == "registered" and registered.p < 1e-6
    assert task.unit == "task" and task.label == "task-level, not registered"
    assert task.tasks == 10 and task.pairs == 1000 and task.difference == pytest.approx(0.084)
    assert task.p > 0.2 and task.low < 0 < task.high  # 4 of 10 task means against: no claim across tasks
    assert "exact over all 1024 sign patterns of 10 task means" in task.method


def test_each_suite_restates_the_tests_over_its_tasks_with_holm_over_that_family() -> None:
    from vla.report.hypotheses import run_tests

    tests = run_tests(Analysis(opposite_run(OPPOSITE)))
    by_suite = {r.suite: r for r in tests.by_suite}
    assert by_suite["up"].difference == pytest.approx(0.30) and by_suite["down"].difference == pytest.approx(
        -0.24
    )
    assert by_suite["up"].p == pytest.approx(2 / 64) and by_suite["down"].p == pytest.approx(2 / 16)
    assert by_suite["up"].p_holm == pytest.approx(2 * 2 / 64) and by_suite["down"].p_holm == pytest.approx(
        2 / 16
    )
    # within a suite every task moves the same: its bootstrap over tasks never leaves the value
    assert (by_suite["up"].low, by_suite["up"].high) == pytest.approx((0.30, 0.30))


def test_a_grid_registered_over_tasks_tests_over_tasks_and_states_the_pooled_test_as_secondary() -> None:
    from vla.report.hypotheses import run_tests

    tests = run_tests(Analysis(opposite_run(MIXED, unit="task")))
    (registered,), (pooled,) = tests.primary, tests.alternate
    assert registered.unit == "task" and registered.label == "registered" and registered.p > 0.2
    assert len(registered.cells) == 20 and all("p_holm" in c for c in registered.cells)  # (task, seed) cells
    assert pooled.unit == "pair" and pooled.label == "per pair, secondary" and pooled.p < 1e-6
    assert pooled.difference == pytest.approx(registered.difference)  # equal cells: the same mean
    bad = opposite_run(MIXED, unit="suite")
    with pytest.raises(ValueError, match=r"unit_of_inference must be one of \['pair', 'task'\], got 'suite'"):
        run_tests(Analysis(bad))


def test_results_json_states_each_tests_unit_tasks_and_pairs() -> None:
    from vla.report.hypotheses import run_tests
    from vla.report.summary import results_json

    a = Analysis(opposite_run(OPPOSITE))
    out = results_json(a, run_tests(a))
    (p1,) = out["primary"]
    assert (p1["unit"], p1["tasks"], p1["pairs"]) == ("pair", 10, 1000) and p1["difference_pp"] == 8.4
    lines = {(s["name"], s.get("label")): s for s in out["secondary"]}
    task = lines[("P1", "task-level, not registered")]
    assert (task["unit"], task["tasks"], task["pairs"]) == ("task", 10, 1000)
    assert task["test"] == "sign-flip over task means; bootstrap over tasks by suite" and task["p"] > 0.2
    up = lines[("P1", "task-level over up, secondary")]
    assert up["suite"] == "up" and up["tasks"] == 6 and up["p_holm"] == pytest.approx(4 / 64)
    aac = next(s for s in out["secondary"] if s["name"] == "nominal: aac - fixed_h16")
    assert aac["unit"] == "pair" and aac["tasks"] == 10


def test_two_seed_blocks_give_intervals_over_tasks_and_each_blocks_value() -> None:
    """Two training seeds make a seed-block bootstrap about the range of two means: the task average's
    interval resamples tasks instead (stratified by suite), one task's its episodes within each block, and
    the blocks' own values are there to show."""
    from vla.eval.stats import cluster_bootstrap_ci
    from vla.eval.task_stats import task_bootstrap_ci

    run = opposite_run(OPPOSITE)
    # seed 1 of every task: fixed_h16 fails its last 20 states too, a seed effect the old interval spread
    for e in run.episodes:
        if e.block.train_seed == 1 and e.result.strategy == "fixed_h16" and e.result.episode >= 30:
            e.result = EpisodeResult(**{**e.result.__dict__, "success": False})
    a = Analysis(run)
    tasks = a.tasks("nominal")
    mean, low, high = a.average("nominal", "fixed_h16", tasks)
    rates = [a.rate("nominal", t, "fixed_h16") for t in tasks]
    assert mean == pytest.approx(np.mean(rates))
    assert (low, high) == task_bootstrap_ci(rates, [a.suite_of(t) for t in tasks])
    blocks = [Analysis.blocks(a.by[("nominal", t, "fixed_h16")]) for t in tasks]
    assert (low, high) != pytest.approx(cluster_bootstrap_ci(blocks, shared_blocks=True))  # not the old one
    values = block_values(a, "nominal", "fixed_h16", tasks)
    assert list(values) == [(0, 0), (1, 0)] and values[(0, 0)] - values[(1, 0)] == pytest.approx(0.4)
    stats = a.pairs("nominal", "aac", "fixed_h16", tasks)
    assert stats["interval"] == "tasks" and set(stats["by_block"]) == {(0, 0), (1, 0)}
    assert stats["by_block"][(1, 0)] - stats["by_block"][(0, 0)] == pytest.approx(0.4)
    one = a.pairs("nominal", "aac", "fixed_h16", ["up-0"])
    assert one["interval"] == "episodes" and one["low"] <= one["difference"] <= one["high"]
    # more than two blocks: the seed-block bootstrap as before
    assert interval_kind([4, 4]) == "blocks" and interval_kind([2, 2]) == "tasks"
    assert interval_kind([1, 1]) == "blocks" and interval_kind([4, 4], over_tasks=True) == "tasks"


def test_the_report_names_its_cells_its_unit_and_what_its_seed_blocks_share() -> None:
    """The primary note names (task, training seed) cells where they are registered so, says the pooled
    test is McNemar on the pooled table with equal cells, restates the tests at the task level; the cells
    table splits by training seed and counts the cells outside the band; blocks on the same states say so,
    and the success table's average says its interval is over tasks (figures left out: they are slow)."""
    from vla.report.benchmark import primary_section
    from vla.report.blocks import average_interval_kind, blocks_share_states
    from vla.report.hypotheses import run_tests
    from vla.report.notes import seed_note, success_note

    a = Analysis(opposite_run(MIXED))
    text = "\n".join(primary_section(a, run_tests(a)))
    assert "the mean over (task, training seed) cells" in text and "(task, condition) cells" not in text
    assert "With 50 pairs in every cell this equals an exact McNemar test on the pooled table" in text
    assert "| P1 | task-level, not registered | aac - fixed_h16 | 10 | 1000 | +8.4 [" in text
    assert "| P1 | task-level over a, secondary | aac - fixed_h16 | 5 | 500 |" in text
    assert "| a-0 | nominal | T0 | — | 50 | 70.0% | yes |" in text  # h16 fails 15 of a-0's 50 states
    assert (
        "| a-3 | nominal | T1 | — | 50 | 100.0% | **no** |" in text
        and "8 of the 20 cells lie outside" in text
    )
    assert blocks_share_states(a) and seed_note(True).startswith("Every block ran the same initial states")
    kind = average_interval_kind(a, "nominal", a.compared_tasks("nominal"))
    assert kind == "tasks" and "bootstrap interval over tasks, stratified by suite" in success_note(kind)
    moved = opposite_run(MIXED)  # each block on states of its own: not shared
    moved.episodes = [e for e in moved.episodes if e.block.train_seed == 0] + [
        Episode(e.block, EpisodeResult(**{**e.result.__dict__, "seed": e.result.seed - 100}))
        for e in moved.episodes
        if e.block.train_seed == 1
    ]
    assert not blocks_share_states(Analysis(moved))


def test_the_near_cap_note_and_the_censored_pilot_line_say_what_fixed_caps_do() -> None:
    from vla.report.context import censored_lines
    from vla.report.notes import near_cap_note

    found = [{"task": "libero_spatial-8", "longest_success": 218, "cap": 220, "block": "pilot/x"}]
    fitted, fixed = censored_lines(found)[0], censored_lines(found, fixed_caps=True)[0]
    assert "`register=true` refuses it" in fitted and "refuses" not in fixed
    assert "reported these and registered" in fixed and "218 of 220" in fixed
    assert "refuses a pilot with one" in near_cap_note(0.1, False)
    assert "refuses" not in near_cap_note(0.1, True) and "10 wait steps included" in near_cap_note(0.1, True)


def test_a_registration_that_moved_beside_its_report_is_cited_where_it_is(tmp_path) -> None:
    """grid.json is a record: it keeps the registration's path at the time. The report cites that path
    and, when the file now lies beside the report (or one folder up, for a pilot report inside its run's
    folder), where it is."""
    from vla.report.benchmark import registration_name

    run = opposite_run(MIXED)
    run.grid["registration"] = "docs/nowhere_any_more/preregistration.md"
    report = tmp_path / "task_given"
    (report / "pilot" / "records").mkdir(parents=True)
    run.meta_dir = report / "pilot" / "records"
    assert registration_name(run) == "docs/nowhere_any_more/preregistration.md"  # not found: as recorded
    (report / "preregistration.md").write_text("registered")
    assert registration_name(run) == (
        f"docs/nowhere_any_more/preregistration.md, since moved to {(report / 'preregistration.md').as_posix()}"
    )
    run.grid["registration"] = "pyproject.toml"  # still where grid.json says: cited as it is
    assert registration_name(run) == "pyproject.toml"


def test_a_blocks_difference_near_zero_is_written_without_a_sign_of_its_rounding() -> None:
    from vla.report.analysis import Comparison
    from vla.report.tables import comparison_table

    stats = {"n": 10, "a_only": 1, "b_only": 1, "difference": 0.0, "low": -0.1, "high": 0.1, "p": 1.0}
    stats |= {"mdd": None, "interval": "tasks", "by_block": {(0, 0): 0.1, (1, 0): -1e-17}}
    (row,) = [
        x
        for x in comparison_table([Comparison("nominal", "a", "b", stats)], [1.0])
        if x.startswith("| nominal")
    ]
    assert row.endswith("| T0/N0 +10.0, T1/N0 +0.0 |")
