from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vla.eval.benchmark_records import Block, Episode
from vla.eval.records import write_episodes_csv
from vla.report.instruction import instruction_check, instruction_markdown, instruction_parts
from vla.types import EpisodeResult

ROOT = Path(__file__).resolve().parents[2]


def episode(condition: str, task: str, seed: int, success: bool, train_seed: int = 0, **kw) -> Episode:
    block = Block("instruction", condition, train_seed, 0)
    return Episode(block, EpisodeResult(task, "fixed_h16", seed, seed, success, 10, 1, 1, **kw))


def outcomes(task: str, right: list[int], wrong: list[int], train_seed: int = 0) -> list[Episode]:
    return [
        episode(c, task, seed, bool(s), train_seed)
        for c, flags in (("nominal", right), ("wrong_instruction", wrong))
        for seed, s in enumerate(flags)
    ]


def test_right_and_wrong_instructions_are_paired_state_by_state_per_suite() -> None:
    eps = outcomes("libero_goal-0", [1, 1, 1, 0], [0, 0, 1, 1]) + outcomes("libero_goal-1", [1, 1], [0, 0])
    eps += outcomes("libero_goal-1", [1], [1], train_seed=1)  # another training seed: its own pair
    eps += [episode("nominal", "libero_goal-1", 7, True)]  # no wrong twin: left out of both sides
    eps += [episode("nominal", "libero_10-3", 0, True), episode("wrong_instruction", "libero_10-3", 0, False)]
    eps += [episode("nominal", "libero_10-3", 1, True, error="env died")]
    eps += [episode("wrong_instruction", "libero_10-3", 1, True)]  # its twin errored: the pair is out
    rows = {r.name: r for r in instruction_check(eps)}
    goal, long_ = rows["libero_goal"], rows["libero_10"]
    assert (goal.pairs, goal.right, goal.wrong, goal.only_right, goal.only_wrong) == (7, 6, 3, 4, 1)
    assert goal.tasks["libero_goal-1"].pairs == 3 and goal.difference_pp == pytest.approx(100 * 3 / 7)
    assert goal.task_p == 0.5  # two task means, both positive: 2 of the 4 sign patterns are as extreme
    assert goal.pair_p == pytest.approx(0.375)  # McNemar 4 against 1
    assert (long_.pairs, long_.right, long_.wrong, long_.task_p) == (1, 1, 0, None)
    assert {k: (r.pairs, r.right, r.wrong) for k, r in goal.seeds.items()} == {0: (6, 5, 2), 1: (1, 1, 1)}
    table = instruction_markdown(list(rows.values()))
    assert "| libero_goal | 7 | 86% [" in table and "| 0: 5/6, 2/6; 1: 1/1, 1/1 |" in table
    assert "| libero_goal-0 | 4 | 3/4 | 2/4 |" in table


def test_the_check_needs_both_conditions_and_one_strategy() -> None:
    with pytest.raises(ValueError, match="no episode of 'fixed_h16' ran under both"):
        instruction_check([episode("nominal", "libero_goal-0", 0, True)])
    two = [
        *outcomes("libero_goal-0", [1], [0]),
        Episode(
            Block("instruction", "nominal", 0, 0), EpisodeResult("libero_goal-0", "aac", 0, 0, True, 9, 1, 1)
        ),
    ]
    with pytest.raises(ValueError, match=r"name one strategy of \['aac', 'fixed_h16'\]"):
        instruction_check(two)
    assert instruction_check(two, "fixed_h16")[0].pairs == 1
    with pytest.raises(ValueError, match="no part with the 'wrong_instruction' condition"):
        instruction_parts({"parts": {"pilot": {"conditions": ["nominal"]}}})


def test_the_script_tables_a_benchmark_root(tmp_path: Path) -> None:
    grid = {"parts": {"instruction_goal": {"conditions": ["nominal", "wrong_instruction"]}, "other": {}}}
    (tmp_path / "grid.json").write_text(json.dumps(grid))
    for condition, flags in (("nominal", [1, 1, 0]), ("wrong_instruction", [0, 0, 0])):
        results = [
            EpisodeResult("libero_goal-2", "fixed_h16", i, 100 + i, bool(s), 50, 4, 4)
            for i, s in enumerate(flags)
        ]
        block = tmp_path / "instruction_goal" / condition / "seed0" / "noise0" / "libero_goal-2"
        write_episodes_csv(results, block / "episodes.csv")
    out = tmp_path / "table.md"
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts/instruction_check.py"), str(tmp_path), "--out", str(out)],
        capture_output=True,
        text=True,
        check=True,
    )
    suites = json.loads(done.stdout.strip().splitlines()[-1])
    assert suites == [
        {
            "suite": "libero_goal",
            "tasks": 1,
            "pairs": 3,
            "right": 2,
            "wrong": 0,
            "difference_pp": 66.67,
            "p_tasks": None,
            "p_pairs": 0.5,
        }
    ]
    assert out.read_text().startswith("| suite | pairs |")
