"""Everything the main run takes from the pilot: the checkpoint sweep, dropped tasks, the best fixed h, the
tuned AAC arm's parameters, computed from pilot records only and enforced at registration."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vla.benchmark import BenchmarkConfig, GridPart, describe_grid, plan
from vla.eval.records import write_episodes_csv
from vla.protocol import check_choices, pilot_choices
from vla.report.sources import report_parts
from vla.types import EpisodeResult

STRATEGIES = {
    "fixed_h4": {"kind": "fixed", "h": 4, "role": "main"},
    "fixed_h16": {"kind": "fixed", "h": 16, "role": "main"},
    "aac": {"kind": "aac", "alpha": 3.0, "execute": "first", "num_samples": 20, "role": "main"},
    "aac_tune_a1p5_mean": {"kind": "aac", "alpha": 1.5, "execute": "mean", "num_samples": 20, "role": "main"},
    "aac_pilot": {"kind": "aac", "alpha": 3.0, "execute": "first", "num_samples": 20, "role": "main"},
    "aac_n5": {"kind": "aac", "alpha": 3.0, "execute": "first", "num_samples": 5, "role": "ablation"},
}


def outcomes(task: str, strategy: str, successes: int, n: int = 10) -> list[EpisodeResult]:
    return [
        EpisodeResult(task, strategy, i, 500 + i, i < successes, 40 if i < successes else 100, 1, 1, None)
        for i in range(n)
    ]


def write(root: Path, part: str, task: str, rows: list[EpisodeResult], noise: int = 0) -> None:
    write_episodes_csv(rows, root / part / "nominal" / "seed0" / f"noise{noise}" / task / "episodes.csv")


def write_sweep(root: Path, sweep: dict[str, dict[str, int]]) -> dict:
    """The checkpoint sweep's records ({checkpoint: {task: successes of 10 at h = 16}}) and their parts."""
    parts = {}
    for checkpoint, rates in sweep.items():
        name = f"pilot_{checkpoint}"
        parts[name] = {"seed_set": "pilot", "checkpoint": f"{checkpoint}.ckpt", "tasks": list(rates)}
        for task, k in rates.items():
            write(root, name, task, outcomes(task, "fixed_h16", k))
    return parts


def pilot_root(root: Path, main_success: int) -> dict:
    """A benchmark root whose pilot says: Lift at epoch_040 (epoch_060 saturates), Door at epoch_060,
    Nut dropped; Lift best at h4, Door at h16; the tuned AAC candidate beats the paper's settings."""
    sweep = {
        "epoch_020": {"Lift": 4, "Door": 6, "Nut": 1},
        "epoch_040": {"Lift": 7, "Door": 7, "Nut": 2},
        "epoch_060": {"Lift": 10, "Door": 8, "Nut": 3},
    }
    parts = write_sweep(root, sweep)
    pilot = {
        "Lift": {"fixed_h4": 8, "fixed_h16": 7, "aac": 5, "aac_tune_a1p5_mean": 8},
        "Door": {"fixed_h4": 3, "fixed_h16": 8, "aac": 7, "aac_tune_a1p5_mean": 8},
        "Nut": {"fixed_h4": 9, "fixed_h16": 1, "aac": 1, "aac_tune_a1p5_mean": 1},  # dropped: never counts
    }
    parts["pilot"] = {"seed_set": "pilot", "tasks": list(pilot)}
    for task, rates in pilot.items():
        write(root, "pilot", task, [r for s, k in rates.items() for r in outcomes(task, s, k)])
    parts["main"] = {"seed_set": "main", "tasks": ["Lift", "Door"]}
    for task in ("Lift", "Door"):  # whatever the main states say, no choice may move
        rows = [r for s in STRATEGIES for r in outcomes(task, s, main_success if s != "fixed_h16" else 0)]
        write(root, "main", task, rows, noise=1)
    return {"parts": parts, "strategies": STRATEGIES}


def test_pilot_choices_follow_from_pilot_records_only(tmp_path: Path) -> None:
    found = []
    for main_success in (0, 10):
        grid = pilot_root(tmp_path / f"run{main_success}", main_success)
        found.append(pilot_choices(tmp_path / f"run{main_success}", grid))
    a, b = found
    assert {k: a[k] for k in ("checkpoints", "best_fixed_h", "strategy_params")} == {
        k: b[k] for k in ("checkpoints", "best_fixed_h", "strategy_params")
    }
    assert a["checkpoints"] == {"Lift": "epoch_040.ckpt", "Door": "epoch_060.ckpt"}
    assert list(a["dropped"]) == ["Nut"] and "30%" in a["dropped"]["Nut"]
    assert a["best_fixed_h"] == {"Lift": "fixed_h4", "Door": "fixed_h16"}  # Nut's h4 win is not counted
    assert a["strategy_params"] == {"aac_pilot": {"alpha": 1.5, "execute": "mean"}}
    assert a["evidence"]["checkpoint_rates"]["epoch_060.ckpt"]["Lift"] == 1.0


def test_a_tie_between_aac_variants_keeps_the_papers_settings(tmp_path: Path) -> None:
    grid = pilot_root(tmp_path, 5)
    for task, k in (("Lift", 5), ("Door", 7)):  # the candidate now only ties with aac
        rows = [r for r in outcomes(task, "aac_tune_a1p5_mean", k)] + outcomes(task, "aac", k)
        write(tmp_path, "pilot", task, rows + outcomes(task, "fixed_h16", 7) + outcomes(task, "fixed_h4", 3))
    chosen = pilot_choices(tmp_path, grid)
    assert chosen["strategy_params"] == {"aac_pilot": {"alpha": 3.0, "execute": "first"}}


def test_a_second_pilot_part_tunes_ours_and_leaves_the_other_choices(tmp_path: Path) -> None:
    grid = pilot_root(tmp_path, 5)
    before = pilot_choices(tmp_path, grid)
    relative = {"kind": "relative", "num_samples": 20, "role": "main"}
    grid["strategies"] = {
        **STRATEGIES,
        "relative": {**relative, "tau": 1.0, "execute": "medoid"},
        "relative_tune_t2": {**relative, "tau": 2.0, "execute": "medoid"},
        "relative_tune_t1_first": {**relative, "tau": 1.0, "execute": "first"},
        "relative_pilot": {**relative, "tau": 1.0, "execute": "medoid"},
    }
    grid["parts"]["pilot_relative"] = {"seed_set": "pilot", "tasks": ["Lift", "Door"]}
    wins = {"relative": (6, 6), "relative_tune_t2": (9, 7), "relative_tune_t1_first": (9, 3)}  # t2: 80%
    for i, task in enumerate(("Lift", "Door")):
        rows = [r for s, k in wins.items() for r in outcomes(task, s, k[i])]
        rows += outcomes(task, "relative_pilot", 10)  # the arm being tuned is never its own candidate
        write(tmp_path, "pilot_relative", task, rows)
    after = pilot_choices(tmp_path, grid)
    assert after["strategy_params"] == {
        "aac_pilot": before["strategy_params"]["aac_pilot"],
        "relative_pilot": {"tau": 2.0, "execute": "medoid"},
    }
    assert {k: after[k] for k in ("checkpoints", "best_fixed_h")} == {
        k: before[k] for k in ("checkpoints", "best_fixed_h")
    }
    assert after["evidence"]["variants"]["relative_pilot"]["rates"]["relative_tune_t2"] == pytest.approx(0.8)


def test_registration_refuses_choices_the_pilot_did_not_make(tmp_path: Path) -> None:
    grid = pilot_root(tmp_path, 5)
    computed = pilot_choices(tmp_path, grid)
    choices = {k: computed[k] for k in ("checkpoints", "dropped", "best_fixed_h", "strategy_params")}
    assert check_choices(tmp_path, {**grid, "choices": choices})["checkpoints"] == computed["checkpoints"]

    edited = {**choices, "best_fixed_h": {"Lift": "fixed_h16", "Door": "fixed_h16"}}
    with pytest.raises(ValueError, match=r"choices.best_fixed_h: the grid has .*fixed_h16.*the pilot"):
        check_choices(tmp_path, {**grid, "choices": edited})

    keeps_nut = {**grid["parts"], "main": {"seed_set": "main", "tasks": ["Lift", "Nut"]}}
    with pytest.raises(ValueError, match=r"parts.main evaluates \['Nut'\], which the pilot dropped"):
        check_choices(tmp_path, {**grid, "parts": keeps_nut, "choices": choices})

    job = tmp_path / "pilot" / "nominal" / "seed0" / "noise0" / "metrics_Lift.job.json"
    job.write_text(json.dumps({"argv": ["python", "evaluate.py", "ckpt_path=/r/train/Lift/seed0/last.ckpt"]}))
    with pytest.raises(ValueError, match=r"not the chosen epoch_040\.ckpt: rerun the pilot part"):
        check_choices(tmp_path, {**grid, "choices": choices})


def benchmark(root: Path, **choices) -> BenchmarkConfig:
    base = {"tasks": ["Lift"], "conditions": ["nominal"], "train_seeds": [0], "noise_seeds": [0]}
    parts = {
        "pilot_e19": GridPart(
            ["fixed_h16"], **base, episodes=20, seed_set="pilot", checkpoint="epoch_019.ckpt"
        ),
        "pilot_e39": GridPart(
            ["fixed_h16"], **base, episodes=20, seed_set="pilot", checkpoint="epoch_039.ckpt"
        ),
        "main": GridPart(["aac", "aac_pilot"], **base, episodes=40, seed_set="main"),
    }
    return BenchmarkConfig(
        root=str(root),
        experiment="robosuite_benchmark_single",
        parts=parts,
        conditions={"nominal": None},
        policies={"Lift": []},
        choices=choices,
    )


def test_the_sweep_evaluates_its_checkpoints_and_the_main_run_takes_the_chosen_params(tmp_path: Path) -> None:
    cfg = benchmark(
        tmp_path,
        checkpoints={"Lift": "epoch_039.ckpt"},
        strategy_params={"aac_pilot": {"alpha": 1.5, "execute": "mean"}},
    )
    jobs = {j.name: j.argv for j in plan(cfg, python="python")}
    ckpt = f"ckpt_path={tmp_path}/train/Lift/seed0/checkpoints"
    assert f"{ckpt}/epoch_019.ckpt" in jobs["pilot_e19_nominal_seed0_noise0_Lift"]
    assert f"{ckpt}/epoch_039.ckpt" in jobs["main_nominal_seed0_noise0_Lift"]  # the chosen one
    main = jobs["main_nominal_seed0_noise0_Lift"]
    assert "strategies.aac_pilot.alpha=1.5" in main and "strategies.aac_pilot.execute=mean" in main
    assert not any(a.startswith("strategies.") for a in jobs["pilot_e19_nominal_seed0_noise0_Lift"])
    described = describe_grid(cfg)["strategies"]
    assert described["aac_pilot"]["alpha"] == 1.5 and described["aac"]["alpha"] == 3.0
    assert describe_grid(cfg)["heads"] == {"Lift": "mlp"}
    cfg.policies["Lift"] = ["model=groot_small"]
    assert describe_grid(cfg)["heads"] == {"Lift": "groot"}  # the report says which head each cell used

    only = [j.name for j in plan(cfg, python="python", only=["pilot_e39"])]
    assert only == ["train_Lift_seed0", "pilot_e39_nominal_seed0_noise0_Lift"]
    with pytest.raises(ValueError, match=r"only=\['pilot'\]: not among the grid's parts"):
        plan(cfg, only=["pilot"])
    twice = {
        **cfg.parts,
        "again": GridPart(["fixed_h16"], ["Lift"], ["nominal"], [0], [0], 20, "pilot", "epoch_019.ckpt"),
    }
    with pytest.raises(ValueError, match="both evaluate"):
        BenchmarkConfig(str(tmp_path), "x", twice, {"nominal": None}, policies={"Lift": []})


def test_the_report_tables_the_main_seed_set_once_it_has_records(tmp_path: Path) -> None:
    parts = {
        "pilot_e19": {"seed_set": "pilot", "checkpoint": "epoch_019.ckpt"},
        "pilot": {"seed_set": "pilot"},
        "main": {"seed_set": "main"},
        "main_displaced": {"seed_set": "main"},
    }
    assert report_parts(tmp_path, parts) == ["pilot", "main", "main_displaced"]  # no main record yet
    write(tmp_path, "main", "Lift", outcomes("Lift", "aac", 5))
    assert report_parts(tmp_path, parts) == ["main", "main_displaced"]  # a part not yet started counts
    assert report_parts(tmp_path, parts, "pilot") == ["pilot"]  # the sweep never joins the tables
    with pytest.raises(ValueError, match="report_seed_set=confirm"):
        report_parts(tmp_path, parts, "confirm")


def test_a_suite_policy_is_chosen_for_on_its_pooled_tasks(tmp_path: Path) -> None:
    """One policy per LIBERO suite: its checkpoint and best fixed h come from the suite's pooled pilot
    episodes and hold for each of its tasks, even where one task alone would choose otherwise; the band
    [0, 1] takes the highest success, where the default band (50-90%) would refuse a saturated one."""
    sweep = {"epoch_039": {"a-0": 9, "a-1": 3, "b-0": 8}, "epoch_059": {"a-0": 6, "a-1": 7, "b-0": 10}}
    parts = write_sweep(tmp_path, sweep)
    pilot = {
        "a-0": {"fixed_h4": 10, "fixed_h16": 2},
        "a-1": {"fixed_h4": 2, "fixed_h16": 9},
        "b-0": {"fixed_h16": 10},
    }
    parts["pilot"] = {"seed_set": "pilot", "tasks": list(pilot)}
    for task, rates in pilot.items():
        write(tmp_path, "pilot", task, [r for s, k in rates.items() for r in outcomes(task, s, k)])
    grid = {"parts": parts, "strategies": STRATEGIES, "policy_tasks": {"A": ["a-0", "a-1"], "B": ["b-0"]}}
    chosen = pilot_choices(tmp_path, {**grid, "checkpoint_band": [0.0, 1.0]})
    assert chosen["checkpoints"] == {
        "a-0": "epoch_059.ckpt",
        "a-1": "epoch_059.ckpt",
        "b-0": "epoch_059.ckpt",
    }
    assert chosen["best_fixed_h"] == {
        "a-0": "fixed_h4",
        "a-1": "fixed_h4",
        "b-0": "fixed_h16",
    }  # 12 vs 11 of 20
    assert chosen["evidence"]["pooled_checkpoint_rates"]["epoch_039.ckpt"] == {"A": 0.6, "B": 0.8}
    assert chosen["evidence"]["checkpoint_rates"]["epoch_039.ckpt"]["a-0"] == 0.9  # per task, for the report
    banded = pilot_choices(tmp_path, grid)  # the default band: B's 100% at epoch 59 is out of it
    assert banded["checkpoints"]["b-0"] == "epoch_039.ckpt"
    from vla.report.context import pilot_tables

    text = "\n".join(pilot_tables(chosen))
    assert "chosen per policy's pooled tasks: the highest within 0-100%" in text and "| A | 60 | 65 |" in text
