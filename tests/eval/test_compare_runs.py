"""Two runs compared paired on shared initial states (vla.report.compare), on records whose answer is known."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_benchmark import KINDS, _write_block
from vla.eval.records import write_description, write_episodes_csv
from vla.eval.stats import mcnemar_exact
from vla.report.compare import compare_runs, comparison_markdown

ROOT = Path(__file__).resolve().parents[2]


def two_runs(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "pretrained", tmp_path / "random"
    for n, (wins_a, wins_b) in enumerate(
        [([1, 1, 1, 0, 1], [0, 1, 0, 0, 0]), ([1, 0, 1, 1, 0], [1, 0, 0, 0, 1])]
    ):
        _write_block(a, "main", "nominal", 0, n, {"fixed_h16": [bool(w) for w in wins_a], "aac": [True] * 5})
        _write_block(b, "main", "nominal", 0, n, {"fixed_h16": [bool(w) for w in wins_b]})
    return a, b


def test_paired_counts_difference_and_p_follow_the_records(tmp_path: Path) -> None:
    a, b = two_runs(tmp_path)
    rows = compare_runs(a, b, "fixed_h16", labels=("pretrained", "random"))
    assert [(r["condition"], r["task"]) for r in rows] == [("nominal", "Lift"), ("nominal", "all")]
    lift = rows[0]
    # A only: block 0 episodes 0, 2, 4; block 1 episodes 2, 3. B only: block 1 episode 4.
    assert (lift["pairs"], lift["a_only"], lift["b_only"]) == (10, 5, 1)
    assert lift["rate_a"] == pytest.approx(0.7) and lift["rate_b"] == pytest.approx(0.3)
    assert lift["difference"] == pytest.approx(0.4) and lift["p"] == pytest.approx(mcnemar_exact(5, 1))
    assert lift["low"] <= lift["difference"] <= lift["high"]
    assert rows[1]["difference"] == pytest.approx(0.4) and rows[1]["pairs"] == 10
    assert lift["a"] == "pretrained:fixed_h16" and lift["b"] == "random:fixed_h16"
    other = compare_runs(a, b, "aac", strategy_b="fixed_h16")  # another strategy of B
    assert other[0]["difference"] == pytest.approx(0.7)


def test_unshared_states_and_unknown_strategies_are_refused(tmp_path: Path) -> None:
    a, b = two_runs(tmp_path)
    _write_block(b, "main", "nominal", 0, 2, {"fixed_h16": [True] * 3})  # a block A never ran
    with pytest.raises(ValueError, match="did not evaluate the same initial states"):
        compare_runs(a, b, "fixed_h16")
    shared = compare_runs(a, b, "fixed_h16", shared_only=True)  # the extra block is left out, not paired
    assert shared[0]["pairs"] == 10 and (shared[0]["dropped_a"], shared[0]["dropped_b"]) == (0, 3)
    assert shared[0]["difference"] == pytest.approx(0.4)
    assert "0 episodes of A and 3 of B left out" in comparison_markdown(shared)
    with pytest.raises(ValueError, match="no episodes of strategy 'ema'"):
        compare_runs(a, b, "ema")
    with pytest.raises(ValueError, match="labels must differ"):
        compare_runs(a, a, "fixed_h16", labels=("x", "x"))


def test_the_script_prints_the_table_and_writes_it(tmp_path: Path) -> None:
    a, b = two_runs(tmp_path)
    out = tmp_path / "docs" / "pretrained_vs_random.md"
    argv = [
        sys.executable,
        str(ROOT / "scripts" / "compare_runs.py"),
        str(a),
        str(b),
        "--strategy",
        "fixed_h16",
    ]
    done = subprocess.run([*argv, "--out", str(out)], capture_output=True, text=True, cwd=ROOT, check=True)
    assert "| nominal | Lift | 10 | 70.0% | 30.0% | 5 | 1 | +40.0" in done.stdout
    assert json.loads(done.stdout.strip().splitlines()[-1])[0]["pairs"] == 10
    assert (
        out.read_text() in done.stdout and json.loads(out.with_suffix(".json").read_text())[0]["a_only"] == 5
    )


def test_runs_under_other_caps_are_refused(tmp_path: Path) -> None:
    """Two grids whose caps differ on the compared task do not give pairs: one run had more time."""
    a, b = two_runs(tmp_path)
    for root, cap in ((a, 120), (b, 200)):
        grid = {
            "parts": {"main": {}},
            "horizons": {"Lift": cap, "Door": 260},
            "conditions": {"nominal": None},
        }
        (root / "grid.json").write_text(json.dumps(grid))
    with pytest.raises(ValueError, match=r"different horizons: \{'Lift': 120\} against \{'Lift': 200\}"):
        compare_runs(a, b, "fixed_h16")
    grid = json.loads((b / "grid.json").read_text())
    (b / "grid.json").write_text(json.dumps({**grid, "horizons": {"Lift": 120}}))  # Door is not compared
    assert compare_runs(a, b, "fixed_h16")[0]["pairs"] == 10


def test_parts_a_report_leaves_out_are_compared_when_named(tmp_path: Path) -> None:
    """An instruction check or a checkpoint sweep names its checkpoint, so a report (and by default a
    comparison) leaves it out; `parts` reads it, as the training-budget comparison of grid=libero4 did."""
    a, b = two_runs(tmp_path)
    for root, wins in ((a, [1, 1, 0, 0]), (b, [1, 1, 1, 1])):
        _write_block(root, "check", "nominal", 0, 5, {"fixed_h16": [bool(w) for w in wins]})
        parts = {
            "main": {"seed_set": "main", "checkpoint": None},
            "check": {"seed_set": "pilot", "checkpoint": "epoch_119.ckpt"},
        }
        (root / "grid.json").write_text(json.dumps({"parts": parts, "horizon": 16}))
    assert [r["pairs"] for r in compare_runs(a, b, "fixed_h16")] == [10, 10]  # the main part only
    check = compare_runs(a, b, "fixed_h16", parts=["check"])
    assert check[0]["pairs"] == 4 and check[0]["difference"] == pytest.approx(-0.5)
    with pytest.raises(ValueError, match=r"parts \['sweep'\] are not among its grid's"):
        compare_runs(a, b, "fixed_h16", parts=["sweep"])


def test_the_pooled_row_carries_the_inference_over_tasks(tmp_path: Path) -> None:
    """Tasks are the protocol's unit: the 'all' row adds a sign-flip and a bootstrap over the tasks'
    paired differences, beside the pooled McNemar on pairs."""
    from vla.eval.task_stats import sign_flip_test
    from vla.types import EpisodeResult

    wins = {
        "Lift": ([1, 1, 0, 0], [1, 1, 1, 1]),
        "Door": ([0, 0, 0, 1], [1, 0, 1, 1]),
        "Stack": ([1, 0, 0, 0], [1, 0, 0, 0]),
    }
    for side, root in enumerate((tmp_path / "a", tmp_path / "b")):
        for task, outcomes in wins.items():
            rows = [
                EpisodeResult(task, "fixed_h16", i, 7 + i, bool(w), 50, 5, 5)
                for i, w in enumerate(outcomes[side])
            ]
            write_episodes_csv(rows, root / "main" / "nominal" / "seed0" / "noise0" / task / "episodes.csv")
        write_description(
            root / "main" / "nominal" / "seed0" / "noise0", 16, {"fixed_h16": KINDS["fixed_h16"]}, "fixed_h16"
        )
    rows = compare_runs(tmp_path / "a", tmp_path / "b", "fixed_h16")
    pooled = rows[-1]
    assert pooled["task"] == "all" and pooled["tasks"] == 3
    assert pooled["difference"] == pytest.approx(-1 / 3)  # (-0.5, -0.5, 0) over three tasks
    assert pooled["p_tasks"] == pytest.approx(sign_flip_test([-0.5, -0.5, 0.0])[0])
    assert pooled["task_low"] <= pooled["difference"] <= pooled["task_high"]
    assert all("p_tasks" not in r for r in rows[:-1])
    assert "Over tasks (nominal): -33.3 pp over 3 tasks" in comparison_markdown(rows)
