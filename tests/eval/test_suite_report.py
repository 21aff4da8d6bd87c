"""The report of a grid whose policies serve suites (LIBERO): primary tests over task x training-seed cells,
the per-suite table beside a published row with its ordering, and success against samples per episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vla.report.analysis import Analysis
from vla.report.sources import Block, Episode, Run
from vla.types import EpisodeResult

SUITES = {"suite_a": ["a-0", "a-1"], "suite_b": ["b-0", "b-1"]}
STRATEGIES = {
    "fixed_h16": {"role": "main", "kind": "fixed", "h": 16, "num_samples": 1},
    "fixed_h4": {"role": "main", "kind": "fixed", "h": 4, "num_samples": 1},
    "ensemble": {"role": "main", "kind": "ensemble", "num_samples": 1},
    "aac_pilot": {"role": "main", "kind": "aac", "num_samples": 20, "alpha": 3.0, "execute": "first"},
}
RATES = {"fixed_h16": 0.5, "fixed_h4": 0.6, "ensemble": 0.7, "aac_pilot": 0.8}
PUBLISHED = {
    "source": "a paper, Table 1",
    "rates": {"suite_a": {"fixed_h4": 94.0, "fixed_h16": 93.6, "aac": 94.4}},
    "average": {"aac": 95.0},
}


def suite_run(states: int = 30, suites: dict[str, list[str]] = SUITES) -> Run:
    """Two suites of two tasks, two training seeds, the same `states` official states under both seeds."""
    rng = np.random.default_rng(3)
    episodes = []
    for tasks in suites.values():
        for task in tasks:
            for seed in (0, 1):
                block = Block("main", "nominal", seed, 0)
                for s, p in RATES.items():
                    samples = STRATEGIES[s]["num_samples"] * 10
                    for i, ok in enumerate(rng.random(states) < p):
                        episodes.append(
                            Episode(block, EpisodeResult(task, s, i, i, bool(ok), 100, 10, samples))
                        )
    grid = {
        "parts": {"main": {"seed_set": "main", "tasks": [t for ts in suites.values() for t in ts]}},
        "policy_tasks": suites,
        "primary": [{"name": "P1", "comparison": "aac_pilot - fixed_h16", "cells": "task_seed"}],
        "choices": {"best_fixed_h": {t: "fixed_h4" for ts in suites.values() for t in ts}},
        "published": PUBLISHED,
    }
    return Run(episodes, {}, STRATEGIES, 16, grid=grid, parts=["main"])


def test_task_seed_cells_split_each_task_by_training_seed_and_keep_the_pooled_mean() -> None:
    from vla.report.hypotheses import primary_results

    run = suite_run()
    (split,) = primary_results(Analysis(run))
    assert len(split.cells) == 8 and split.pairs == 4 * 2 * 30
    assert {(c["task"], c["train_seed"]) for c in split.cells} == {
        (t, s) for t in ["a-0", "a-1", "b-0", "b-1"] for s in (0, 1)
    }
    assert all(c["pairs"] == 30 for c in split.cells)
    run.grid["primary"] = [{"name": "P1", "comparison": "aac_pilot - fixed_h16"}]
    (pooled,) = primary_results(Analysis(run))
    assert len(pooled.cells) == 4 and all(c["train_seed"] is None for c in pooled.cells)
    # equal cells: the mean of the cell means is the same either way, and so is the pair count
    assert split.difference == pytest.approx(pooled.difference) and split.pairs == pooled.pairs
    run.grid["primary"] = [{"name": "P1", "comparison": "aac_pilot - fixed_h16", "cells": "seed"}]
    with pytest.raises(ValueError, match="cells must be one of"):
        primary_results(Analysis(run))


def test_the_suite_table_sets_ours_beside_the_published_row_and_reads_both_orderings() -> None:
    from vla.report.suites import ordering, suite_rows, suite_table

    a = Analysis(suite_run())
    rows = suite_rows(a, SUITES, PUBLISHED)
    first = [r for r in rows if r["group"] == "suite_a"]
    assert [r["strategy"] for r in first] == [
        "fixed_h16",
        "fixed_h4",
        "ensemble",
        "aac_pilot",
        "published fixed_h4",
    ]
    assert (
        first[0]["role"] == "h = 16" and first[1]["role"] == "best_fixed_pilot" and first[3]["role"] == "AAC"
    )
    assert first[0]["episodes"] == 2 * 2 * 30 and first[0]["published"] == pytest.approx(0.936)
    assert first[3]["published"] == pytest.approx(0.944)  # aac_pilot is held against the paper's aac
    assert first[2]["published"] is None  # the paper has no ensembling row
    for r in first[:4]:
        assert r["low"] <= r["success"] <= r["high"]
    mean = np.mean([a.rate("nominal", t, "aac_pilot") for t in SUITES["suite_a"]])
    assert first[3]["success"] == pytest.approx(mean)
    ours = ordering(rows, "nominal", "suite_a", "success")
    assert ours.endswith("(holds)") and ours.startswith("AAC ")
    assert (
        ordering(rows, "nominal", "suite_a", "published") == "AAC 94.4 >= best fixed 94.0 >= h16 93.6 (holds)"
    )
    assert ordering(rows, "nominal", "suite_b", "published") is None  # nothing published for suite_b
    text = "\n".join(suite_table(rows, PUBLISHED))
    assert "| nominal | suite_a | aac_pilot | AAC | 2 | 120 |" in text and "| 94.4 |" in text
    assert "published not given" in text and "The published average over its suites: aac 95.0" in text
    # a reversed ordering is said so
    flipped = [dict(r, success=1 - r["success"]) if "success" in r else r for r in rows]
    assert ordering(flipped, "nominal", "suite_a", "success").endswith("(does not hold)")


def test_all_suites_set_ours_over_every_task_beside_the_published_average_of_the_same_suites() -> None:
    from vla.report.suites import ALL_SUITES, ordering, suite_rows, suite_table

    published = {
        **PUBLISHED,
        "rates": {
            "suite_a": {"fixed_h4": 94.0, "fixed_h16": 93.6, "aac": 94.4},
            "suite_b": {"fixed_h4": 95.4, "fixed_h16": 97.2, "aac": 98.6},
        },
    }
    a = Analysis(suite_run())
    rows = suite_rows(a, SUITES, published)
    every = [r for r in rows if r["group"] == ALL_SUITES]
    assert [r["strategy"] for r in every] == [
        "fixed_h16",
        "fixed_h4",
        "ensemble",
        "aac_pilot",
        "published fixed_h16",  # the best of the two suites' averages: 95.4 against fixed_h4's 94.7
    ]
    tasks = [t for ts in SUITES.values() for t in ts]
    for r in every[:4]:
        assert r["tasks"] == 4 and r["episodes"] == 4 * 2 * 30
        mean = np.mean([a.rate("nominal", t, r["strategy"]) for t in tasks])
        assert r["success"] == pytest.approx(mean) and r["low"] <= r["success"] <= r["high"]
    assert every[0]["published"] == pytest.approx(0.954) and every[3]["published"] == pytest.approx(0.965)
    assert every[1]["published"] == pytest.approx(0.947) and every[2]["published"] is None
    assert every[4]["published"] == pytest.approx(0.954)
    assert ordering(rows, "nominal", ALL_SUITES, "published") == (
        "AAC 96.5 >= best fixed 95.4 >= h16 95.4 (holds)"
    )
    assert "- all suites (nominal): ours AAC " in "\n".join(suite_table(rows, published))
    # one suite published, the other not: no published average of the two
    rows = suite_rows(a, SUITES, PUBLISHED)
    assert {r["published"] for r in rows if r["group"] == ALL_SUITES} == {None}
    # one suite tabled: no all-suites rows
    assert not [
        r for r in suite_rows(a, {"suite_a": SUITES["suite_a"]}, published) if r["group"] == ALL_SUITES
    ]


def test_all_suites_weigh_each_suite_the_same_and_keep_each_suites_own_best_fixed_h() -> None:
    from vla.report.suites import ALL_SUITES, ordering, suite_rows

    suites = {"suite_a": ["a-0", "a-1", "a-2"], "suite_b": ["b-0"]}
    run = suite_run(states=20, suites=suites)
    run.grid["choices"]["best_fixed_h"]["b-0"] = "fixed_h16"  # the suites' pilots chose differently
    run.episodes = [
        e for e in run.episodes if not (e.result.task == "b-0" and e.result.strategy == "ensemble")
    ]
    a = Analysis(run)
    every = {r["strategy"]: r for r in suite_rows(a, suites, PUBLISHED) if r["group"] == ALL_SUITES}
    composite = "best_fixed_pilot (suite_a fixed_h4, suite_b fixed_h16)"
    assert list(every) == ["fixed_h16", composite, "fixed_h4", "aac_pilot"]  # no ensemble: suite_b lacks it
    rate = a.rate
    for arm in ("fixed_h16", "aac_pilot"):  # the mean of the suites' means, not of the four tasks
        per_suite = [
            np.mean([rate("nominal", t, arm) for t in suites["suite_a"]]),
            rate("nominal", "b-0", arm),
        ]
        assert every[arm]["success"] == pytest.approx(np.mean(per_suite))
    own = [
        np.mean([rate("nominal", t, "fixed_h4") for t in suites["suite_a"]]),
        rate("nominal", "b-0", "fixed_h16"),
    ]
    row = every[composite]
    assert row["success"] == pytest.approx(np.mean(own)) and row["marks"] == ["best"]
    assert row["tasks"] == 4 and row["episodes"] == 4 * 2 * 20 and row["low"] <= row["success"] <= row["high"]
    assert every["fixed_h4"]["marks"] == [] and every["fixed_h16"]["marks"] == ["base"]
    rows = suite_rows(a, suites, PUBLISHED)
    assert f"best fixed {100 * row['success']:.1f}" in ordering(rows, "nominal", ALL_SUITES, "success")


def test_success_against_samples_and_per_suite_are_drawn(tmp_path: Path) -> None:
    from vla.report.benchmark import build
    from vla.report.figures import success_vs_samples, suite_success
    from vla.report.hypotheses import run_tests

    a = Analysis(suite_run(states=10))
    text = build(a, run_tests(a), tmp_path, [], [])
    assert "## Success per suite, beside the published row" in text and "Published: a paper, Table 1." in text
    for suite in SUITES:
        assert (tmp_path / "figures" / f"success_vs_samples_nominal_{suite}.png").stat().st_size > 0
        assert f"figures/success_vs_samples_nominal_{suite}.png" in text
    suite_figure = tmp_path / "figures" / "suite_success_nominal.png"  # the suite table as bars
    assert suite_figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figures/{suite_figure.name}" in text
    with pytest.raises(ValueError, match="at least one row with our success"):
        suite_success([{"group": "g", "strategy": "aac", "published": 0.9}], tmp_path / "z.png")
    with pytest.raises(ValueError, match="at least one strategy"):
        success_vs_samples([], tmp_path / "x.png")
    with pytest.raises(ValueError, match="must be > 0"):
        success_vs_samples(
            [{"strategy": "s", "samples": 0, "success": 0.5, "low": 0.4, "high": 0.6}], tmp_path / "y.png"
        )


def test_a_published_row_is_checked_against_the_groups() -> None:
    from vla.grid import BenchmarkConfig

    part = {
        "strategies": ["fixed_h16"],
        "tasks": ["a-0"],
        "conditions": ["nominal"],
        "train_seeds": [0],
        "noise_seeds": [0],
        "episodes": 1,
    }
    base = dict(
        root="r",
        experiment="e",
        parts={"p": part},
        conditions={"nominal": None},
        policies={"suite_a": []},
        policy_tasks={"suite_a": ["a-0"]},
    )
    BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": {"aac": 94.4}}})
    with pytest.raises(ValueError, match=r"published.rates.suite_b: not among the policy groups"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_b": {"aac": 94.4}}})
    with pytest.raises(ValueError, match="rates must be percentages"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": {"aac": 944.0}}})
    with pytest.raises(ValueError, match=r"published\.source"):
        BenchmarkConfig(**base, published={"rates": {}})
    with pytest.raises(ValueError, match=r"arms \['AAC'\] are not fixed_h<N> or aac"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": {"AAC": 94.4}}})
    with pytest.raises(ValueError, match="a fraction"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": {"aac": 0.944}}})
    with pytest.raises(ValueError, match="rates must be percentages"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": {"aac": True}}})
    with pytest.raises(ValueError, match=r"expected \{arm: %\}"):
        BenchmarkConfig(**base, published={"source": "s", "rates": {"suite_a": [94.4]}})
    with pytest.raises(ValueError, match=r"primary test P1: cells must be one of \['task', 'task_seed'\]"):
        BenchmarkConfig(**base, primary=[{"name": "P1", "comparison": "a - b", "cells": "seeds"}])


def test_a_table_of_many_tasks_turns_to_a_row_per_task() -> None:
    """Twenty LIBERO tasks as columns make a line no one reads: beyond WIDE_TABLE tasks, a row per task."""
    from vla.report.tables import WIDE_TABLE, _cell, success_table

    few = success_table(Analysis(suite_run(states=5)), "nominal")
    assert few[0].startswith("| strategy | a-0 (n = 10) |")
    many = {"suite_a": [f"a-{i}" for i in range(WIDE_TABLE + 1)]}
    lines = success_table(Analysis(suite_run(states=5, suites=many)), "nominal")
    assert lines[0] == "| task | fixed_h16 | fixed_h4 | ensemble | aac_pilot |"
    rows = [line for line in lines if line.startswith("| a-")]
    assert [r.split(" | ")[0] for r in rows] == [f"| a-{i} (n = 10)" for i in range(WIDE_TABLE + 1)]
    assert any(line.startswith("| **average of") for line in lines)
    a = Analysis(suite_run(states=5, suites=many))
    lines = success_table(a, "nominal")
    a3 = next(line for line in lines if line.startswith("| a-3 ")).split(" | ")
    assert a3[4].strip("*| ") == _cell(a.by[("nominal", "a-3", "aac_pilot")])  # the 4th strategy's column


def test_the_near_cap_table_turns_too_and_keeps_its_totals() -> None:
    from vla.report.check_tables import near_cap_table
    from vla.report.tables import WIDE_TABLE

    cells = [f"t{i}" for i in range(WIDE_TABLE + 1)]
    counts = [
        {"strategy": s, "condition": "nominal", "task": t, "caps": [220], "near_cap": i % 2, "successes": 5}
        for s in ("fixed_h16", "aac")
        for i, t in enumerate(cells)
    ]
    lines = near_cap_table(counts)
    assert lines[0] == "| cell | fixed_h16 | aac |"
    assert lines[2] == "| t0 / nominal (cap 220) | 0 of 5 | 0 of 5 |"
    assert lines[3] == "| t1 / nominal (cap 220) | 1 of 5 | 1 of 5 |"
    assert lines[-2] == f"| **total** | 3 of {5 * len(cells)} | 3 of {5 * len(cells)} |"


def test_the_grid_line_names_one_policy_a_policy_per_task_or_the_suites_policies() -> None:
    from vla.report.context import policies_line

    assert policies_line({}, "lift", capital=True) == "Policy `experiment=lift`"
    per_task = {"policies": {"Lift": [], "Can": ["trainer.max_epochs=120"]}}
    assert (
        policies_line(per_task, "single")
        == "policy per task `experiment=single`; overrides: Can: trainer.max_epochs=120"
    )
    suites = {"policies": {"suite_a": ["experiment=a"], "suite_b": []}, "policy_tasks": SUITES}
    assert policies_line(suites, "a") == "policies `suite_a` (experiment=a), `suite_b` (the grid experiment)"


def test_edge_cases_of_the_suite_rows() -> None:
    """h = 16 chosen as the best fixed h is one row with both roles; pilot-part episodes never enter a
    primary cell; a perturbed condition gets no published numbers; an AAC arm is found by kind."""
    from vla.report.hypotheses import primary_results
    from vla.report.suites import ordering, suite_rows

    run = suite_run(states=10)
    run.grid["choices"]["best_fixed_h"] = {t: "fixed_h16" for ts in SUITES.values() for t in ts}
    rows = [r for r in suite_rows(Analysis(run), SUITES, PUBLISHED) if r["group"] == "suite_a"]
    assert [r["strategy"] for r in rows].count("fixed_h16") == 1
    assert rows[0]["role"] == "h = 16 and best_fixed_pilot" and rows[0]["marks"] == ["base", "best"]
    assert (
        ordering(rows, "nominal", "suite_a", "published") == "AAC 94.4 >= best fixed 94.0 >= h16 93.6 (holds)"
    )
    # a pilot part's episodes (of the same tasks and states) are not main cells' pairs
    pilot = [
        Episode(
            Block("pilot", "nominal", 0, 0), EpisodeResult("a-0", s, 100 + i, 100 + i, False, 100, 10, 10)
        )
        for s in ("aac_pilot", "fixed_h16")
        for i in range(7)
    ]
    run.episodes += pilot
    run.grid["parts"]["pilot"] = {"seed_set": "pilot", "tasks": ["a-0"]}
    (p1,) = primary_results(Analysis(run))
    assert {c["pairs"] for c in p1.cells} == {10}
    # another condition: ours tabled, the published nominal numbers not set beside it
    moved = [
        Episode(Block("main", "moved", e.block.train_seed, 0), e.result)
        for e in run.episodes
        if e.block.part == "main"
    ]
    run.episodes += moved
    rows = suite_rows(Analysis(run), SUITES, PUBLISHED)
    assert {r["published"] for r in rows if r["condition"] == "moved"} == {None}
    assert any(r["published"] for r in rows if r["condition"] == "nominal")
    # an AAC arm under another name is the AAC of the ordering
    run = suite_run(states=10)
    run.strategies = {("adaptive" if k == "aac_pilot" else k): v for k, v in run.strategies.items()}
    for e in run.episodes:
        if e.result.strategy == "aac_pilot":
            e.result = EpisodeResult(**{**e.result.__dict__, "strategy": "adaptive"})
    rows = suite_rows(Analysis(run), SUITES, PUBLISHED)
    assert ordering(rows, "nominal", "suite_a", "success") is not None
    assert next(r for r in rows if r["strategy"] == "adaptive")["published"] == pytest.approx(0.944)
