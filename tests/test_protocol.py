"""The benchmark protocol as code: disjoint seed sets, the registration check, the cap check, and choices
made from pilot records only."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from vla.benchmark import BenchmarkConfig, GridPart, eval_seed, grid_record, plan, save_grid, save_report_grid
from vla.protocol import (
    best_fixed_h,
    block_seed,
    check_caps,
    check_disjoint,
    check_pilot_caps,
    choose_on_pilot,
    select_checkpoints,
)
from vla.registration import deviations, read_registration, write_registration
from vla.report.sources import Block, Episode
from vla.types import EpisodeResult


def grid(root: Path, **changes) -> BenchmarkConfig:
    part = {
        "strategies": ["fixed_sweep", "aac"],
        "tasks": ["Lift", "Door"],
        "conditions": ["nominal"],
        "train_seeds": [0],
        "noise_seeds": [0, 1],
        "episodes": 80,
        "seed_set": "main",
    }
    cfg = BenchmarkConfig(
        root=str(root),
        experiment="robosuite_benchmark",
        parts={"main": GridPart(**part)},
        conditions={"nominal": None},
        caps={"Lift": 100, "Door": 200},
        primary=[{"name": "P1", "comparison": "aac - fixed_h16"}],
        choices={"best_fixed_h": {"Lift": "fixed_h4", "Door": "fixed_h16"}},
    )
    return dataclasses.replace(cfg, **changes)


def test_seed_sets_are_disjoint_and_reach_the_jobs(tmp_path: Path) -> None:
    counts = check_disjoint(["Lift", "Door"], 160, train_seeds=[0, 1], noise_seeds=[0, 1, 2])
    assert counts == {"pilot": 2 * 6 * 160, "main": 2 * 6 * 160, "confirm": 2 * 6 * 160}
    assert len({block_seed(s, 0, 0) for s in ("pilot", "main", "confirm")}) == 3
    with pytest.raises(ValueError, match="seed_set"):
        block_seed("test", 0, 0)
    cfg = grid(tmp_path)
    evals = [j for j in plan(cfg, python="python") if j.name.startswith("main_")]
    assert {f"seed={eval_seed(0, n, 'main')}" for n in (0, 1)} == {
        a for j in evals for a in j.argv if a.startswith("seed=")
    }
    assert eval_seed(0, 0) == 1000  # grids without a seed set keep their seeds (and their finished jobs)


def test_the_registration_catches_a_changed_grid(tmp_path: Path) -> None:
    registered = grid(tmp_path / "run")
    path = write_registration(grid_record(registered), tmp_path / "preregistration.md")
    text = path.read_text()
    assert "**P1**: aac - fixed_h16" in text and "seed_set" in text
    assert "- `main` (main): 160 paired initial states per cell: Lift / nominal, Door / nominal" in text
    assert read_registration(path)["parts"]["main"]["episodes"] == 80

    same = dataclasses.replace(registered, registration=str(path))
    assert grid_record(same)["deviations"] == []
    save_grid(same)
    assert json.loads((tmp_path / "run" / "grid.json").read_text())["deviations"] == []

    part = dataclasses.replace(registered.parts["main"], episodes=60, tasks=["Lift"])
    changed = dataclasses.replace(same, parts={"main": part}, caps={"Lift": 120, "Door": 200})
    found = grid_record(changed)["deviations"]
    assert any(d.startswith("parts.main.episodes: registered 80, ran 60") for d in found)
    assert any(d.startswith("parts.main.tasks:") for d in found)
    assert any(d.startswith("horizons.Lift: registered 100, ran 120") for d in found)
    with pytest.raises(ValueError, match="deviates from its registration"):
        save_grid(changed)
    save_grid(changed, allow_deviations=True)  # run anyway: every deviation goes to grid.json and the report
    assert json.loads((tmp_path / "run" / "grid.json").read_text())["deviations"] == found


def test_a_part_registered_before_initial_states_existed_ran_sampled_ones() -> None:
    """Registrations written before parts named their initial states (the committed robosuite one) ran
    sampled states: a run of the same grid today, which writes initial_states: sampled, does not deviate."""
    part = {"tasks": ["Lift"], "episodes": 80}
    registered = {"parts": {"main": part}}
    assert deviations(registered, {"parts": {"main": {**part, "initial_states": "sampled"}}}) == []
    found = deviations(registered, {"parts": {"main": {**part, "initial_states": "official"}}})
    assert found == ['parts.main.initial_states: registered "sampled", ran "official"']


def test_a_report_without_registration_keeps_the_runs_registration(tmp_path: Path) -> None:
    """`report_only=true` without `registration=` rewrites grid.json: it keeps the registration the run
    named, and still lists a deviation of the grid as configured now."""
    registered = grid(tmp_path / "run")
    path = write_registration(grid_record(registered), tmp_path / "preregistration.md")
    save_grid(dataclasses.replace(registered, registration=str(path)))
    save_report_grid(registered)  # registration=None on the command line
    kept = json.loads((tmp_path / "run" / "grid.json").read_text())
    assert kept["registration"] == str(path) and kept["deviations"] == []
    part = dataclasses.replace(registered.parts["main"], episodes=60)
    save_report_grid(dataclasses.replace(registered, parts={"main": part}))  # never refused
    found = json.loads((tmp_path / "run" / "grid.json").read_text())["deviations"]
    assert any(d.startswith("parts.main.episodes: registered 80, ran 60") for d in found)
    fresh = grid(tmp_path / "other")
    save_report_grid(fresh)  # no grid.json yet, none named: no registration
    assert json.loads((tmp_path / "other" / "grid.json").read_text()).get("registration") is None


def episodes(task: str, strategy: str, outcomes: list[tuple[bool, int]], error_at: int | None = None):
    return [
        EpisodeResult(task, strategy, i, 100 + i, ok, length, 1, 1, "died" if i == error_at else None)
        for i, (ok, length) in enumerate(outcomes)
    ]


def test_caps_must_fit_the_pilot_successes() -> None:
    pilot = episodes("Lift", "fixed_h16", [(True, 40), (True, 50), (False, 100), (True, 60)])
    pilot += episodes("Door", "fixed_h16", [(True, 150), (True, 190), (False, 200)])
    report = check_caps(pilot, {"Lift": 100, "Door": 400})
    assert report["Lift"] == {"cap": 100, "median_success_length": 50, "longest_success": 60}
    with pytest.raises(ValueError, match=r"Door: cap 200 is below 2 x .* median successful length 170"):
        check_caps(pilot, {"Lift": 100, "Door": 200})
    with pytest.raises(ValueError, match=r"Lift: cap 60 .* not above their longest success 60"):
        check_caps(pilot, {"Lift": 60, "Door": 400}, factor=1.0)
    with pytest.raises(ValueError, match="Door: no rollout cap"):
        check_caps(pilot, {"Lift": 100})


def test_registration_checks_the_caps_on_the_pilot_records(tmp_path: Path) -> None:
    from vla.eval.records import write_episodes_csv

    parts = {"pilot": {"seed_set": "pilot"}, "main": {"seed_set": "main"}}
    with pytest.raises(ValueError, match="no pilot records"):
        check_pilot_caps(tmp_path, parts, {"Lift": 100})
    pilot = episodes("Lift", "fixed_h16", [(True, 40), (True, 70), (False, 100)])
    write_episodes_csv(pilot, tmp_path / "pilot" / "nominal" / "seed0" / "noise0" / "Lift" / "episodes.csv")
    main = episodes("Lift", "fixed_h16", [(True, 99)] * 3)  # main records never set a cap
    write_episodes_csv(main, tmp_path / "main" / "nominal" / "seed0" / "noise1" / "Lift" / "episodes.csv")
    assert check_pilot_caps(tmp_path, parts, {"Lift": 120})["Lift"]["longest_success"] == 70
    with pytest.raises(ValueError, match=r"Lift: cap 100 is below 2 x"):
        check_pilot_caps(tmp_path, parts, {"Lift": 100})
    with pytest.raises(ValueError, match="pilot seed set"):
        check_pilot_caps(tmp_path, {"main": {"seed_set": "main"}}, {"Lift": 120})
    # a held-out part's own caps are the ones its jobs run under: checked, and the refusal names the part
    own = {**parts, "confirm": {"seed_set": "confirm", "tasks": ["Lift"], "horizons": {"Lift": 100}}}
    with pytest.raises(ValueError, match=r"(?s)parts.confirm: rollout caps .*Lift: cap 100"):
        check_pilot_caps(tmp_path, own, {"Lift": 120})


def test_choices_come_from_pilot_records_only() -> None:
    fixed = {"fixed_h4": 4, "fixed_h8": 8, "fixed_h16": 16}
    pilot = (
        episodes("Lift", "fixed_h4", [(True, 30)] * 7 + [(False, 100)] * 3)
        + episodes("Lift", "fixed_h8", [(True, 30)] * 7 + [(False, 100)] * 3)
        + episodes("Lift", "fixed_h16", [(True, 30)] * 5 + [(False, 100)] * 5)
        + episodes("Door", "fixed_h4", [(True, 150)] * 2 + [(False, 200)] * 8)
        + episodes("Door", "fixed_h16", [(True, 150)] * 9 + [(False, 200)] * 1, error_at=9)
    )
    chosen = best_fixed_h(pilot, fixed)
    assert chosen == {"Lift": "fixed_h8", "Door": "fixed_h16"}  # a tie goes to the longer h
    # from a whole benchmark: whatever the main run's records say, the choice is the pilot's
    parts = {"pilot": {"seed_set": "pilot"}, "main": {"seed_set": "main"}}
    pilot_block, main_block = Block("pilot", "nominal", 0, 0), Block("main", "nominal", 0, 0)
    main_a = episodes("Lift", "fixed_h16", [(True, 30)] * 10) + episodes("Door", "fixed_h4", [(True, 9)] * 10)
    main_b = episodes("Lift", "fixed_h4", [(False, 100)] * 10) + episodes(
        "Door", "fixed_h16", [(False, 9)] * 10
    )
    assert best_fixed_h(main_a, fixed) != chosen  # what a choice on the main states would have made
    for main in (main_a, main_b, []):
        run = [Episode(pilot_block, r) for r in pilot] + [Episode(main_block, r) for r in main]
        assert choose_on_pilot(run, parts, fixed) == chosen

    by_checkpoint = {
        "epoch_20": episodes("Lift", "fixed_h16", [(True, 30)] * 4 + [(False, 100)] * 6),
        "epoch_40": episodes("Lift", "fixed_h16", [(True, 30)] * 7 + [(False, 100)] * 3),
        "epoch_60": episodes("Lift", "fixed_h16", [(True, 30)] * 10),
    }
    assert select_checkpoints(by_checkpoint, "fixed_h16") == {
        "Lift": {"checkpoint": "epoch_40", "pilot_success": 0.7}  # 100% is saturated, 40% too weak
    }
    dropped = select_checkpoints({"epoch_20": by_checkpoint["epoch_20"]}, "fixed_h16")["Lift"]
    assert dropped["checkpoint"] is None and "dropped" in dropped["reason"]


def test_one_policy_per_task_plans_per_task_trainings_and_evaluations(tmp_path: Path) -> None:
    cfg = grid(
        tmp_path,
        policies={"Lift": [], "Door": ["data.num_demos=200"]},
        choices={"checkpoints": {"Door": "epoch_039.ckpt"}},
    )
    jobs = {j.name: j for j in plan(cfg, python="python")}
    assert {n for n in jobs if n.startswith("train_")} == {"train_Lift_seed0", "train_Door_seed0"}
    door = jobs["train_Door_seed0"].argv
    assert "env.task=Door" in door and door[-1] == "data.num_demos=200"
    lift_eval, door_eval = jobs["main_nominal_seed0_noise1_Lift"], jobs["main_nominal_seed0_noise1_Door"]
    assert lift_eval.after == ["train_Lift_seed0"] and "tasks=[Lift]" in lift_eval.argv
    assert lift_eval.done.name == "metrics_Lift.json" and "metrics_file=metrics_Lift.json" in lift_eval.argv
    assert (
        f"ckpt_path={tmp_path}/train/Door/seed0/checkpoints/epoch_039.ckpt" in door_eval.argv
    )  # pilot-chosen
    assert f"ckpt_path={tmp_path}/train/Lift/seed0/checkpoints/last.ckpt" in lift_eval.argv
    with pytest.raises(ValueError, match=r"tasks \['Door'\] are evaluated but have no policy"):
        grid(tmp_path, policies={"Lift": []})


def test_only_trains_the_policies_the_selected_parts_evaluate(tmp_path: Path) -> None:
    cfg = grid(tmp_path, policies={"Lift": [], "Door": []})
    lift_only = GridPart(["aac"], ["Lift"], ["nominal"], [0], [0], 5, seed_set="pilot")
    cfg = dataclasses.replace(cfg, parts={**cfg.parts, "lift": lift_only})
    trains = {j.name for j in plan(cfg, python="python", only=["lift"]) if j.name.startswith("train_")}
    assert trains == {"train_Lift_seed0"}  # Door's policy: no selected part evaluates it
    assert {j.name for j in plan(cfg, python="python") if j.name.startswith("train_")} == {
        "train_Lift_seed0",
        "train_Door_seed0",
    }


def test_suggested_caps_fit_the_check_with_room() -> None:
    from vla.protocol import suggest_caps

    pilot = episodes("Lift", "fixed_h16", [(True, 40), (True, 50), (False, 100), (True, 60)])
    pilot += episodes("Door", "fixed_h16", [(True, 150), (True, 290), (False, 400)])
    caps = suggest_caps(pilot)
    assert caps == {"Door": 440, "Lift": 100}  # Door: 2 x median 220 = 440 > 1.2 x 290; Lift: 2 x 50
    check_caps(pilot, caps)  # accepted


def test_the_cap_check_skips_tasks_the_main_run_does_not_evaluate(tmp_path: Path) -> None:
    from vla.eval.records import write_episodes_csv

    parts = {"pilot": {"seed_set": "pilot"}, "main": {"seed_set": "main", "tasks": ["Lift"]}}
    write_episodes_csv(
        episodes("Lift", "fixed_h16", [(True, 40)]), tmp_path / "pilot/nominal/seed0/noise0/Lift/episodes.csv"
    )
    write_episodes_csv(
        episodes("Nut", "fixed_h16", [(True, 300)]), tmp_path / "pilot/nominal/seed0/noise0/Nut/episodes.csv"
    )
    assert set(check_pilot_caps(tmp_path, parts, {"Lift": 100, "Nut": 10})) == {"Lift"}  # Nut was dropped


def test_registration_refuses_a_pilot_success_in_the_last_tenth_of_its_cap(tmp_path: Path) -> None:
    """Stack's longest pilot success was 600 steps under the pilot's cap of 600: the cap may have cut longer
    successes off, so the main cap fitted to it is fitted to a censored maximum. Registering is refused,
    naming the task, the longest success and the cap, until the pilot block is rerun under a higher cap."""
    from vla.eval.records import write_episodes_csv
    from vla.protocol import censored_pilots, check_uncensored
    from vla.registration import register

    block = tmp_path / "pilot" / "nominal" / "seed0" / "noise0"
    write_episodes_csv(
        episodes("Stack", "fixed_h16", [(True, 300), (True, 600), (False, 600)]), block / "Stack/episodes.csv"
    )
    write_episodes_csv(episodes("Lift", "fixed_h16", [(True, 40), (True, 89)]), block / "Lift/episodes.csv")
    parts = {
        "pilot": {"seed_set": "pilot", "horizons": {"Stack": 600, "Lift": 100}},
        "main": {
            "seed_set": "main",
            "tasks": ["Stack", "Lift"],
            "train_seeds": [0],
            "noise_seeds": [0],
            "episodes": 4,
        },
    }
    caps = {"Stack": 1300, "Lift": 200}  # the main caps fit the (censored) pilot: check_caps accepts them
    assert check_pilot_caps(tmp_path, parts, caps)["Stack"]["longest_success"] == 600
    assert censored_pilots(tmp_path, parts, caps) == [
        {
            "part": "pilot",
            "block": "pilot/nominal/seed0/noise0/Stack",
            "task": "Stack",
            "longest_success": 600,
            "cap": 600,
        }
    ]  # Lift's 89 of 100 lies below the last 10%
    with pytest.raises(ValueError, match=r"Stack: longest pilot success 600 steps of a cap of 600 .*rerun"):
        check_uncensored(tmp_path, parts, caps)
    path = tmp_path / "preregistration.md"
    with pytest.raises(ValueError, match=r"Stack: longest pilot success 600 steps of a cap of 600"):
        register(tmp_path, {"parts": parts}, caps, path)
    assert not path.exists()  # nothing registered
    raised = {**parts, "pilot": {**parts["pilot"], "horizons": {"Stack": 700, "Lift": 100}}}
    assert censored_pilots(tmp_path, raised, caps) == []  # 600 of 700: below the last 10% (630)


def test_a_policy_per_suite_trains_once_and_evaluates_its_tasks_together(tmp_path: Path) -> None:
    """LIBERO's shape: one policy serves a suite of tasks (its own experiment, no env.task), the others one
    task each; each policy's tasks are one evaluation, from that policy's chosen checkpoint."""
    part = GridPart(["aac"], ["Lift", "Door", "Stack"], ["nominal"], [0], [1], 5, seed_set="main")
    cfg = grid(
        tmp_path,
        parts={"main": part},
        policies={"suite": ["experiment=libero_object", "trainer.max_epochs=3"], "Door": []},
        policy_tasks={"suite": ["Lift", "Stack"]},
        choices={"checkpoints": {"Lift": "epoch_039.ckpt", "Stack": "epoch_039.ckpt"}},
    )
    jobs = {j.name: j for j in plan(cfg, python="python")}
    assert {n for n in jobs if n.startswith("train_")} == {"train_suite_seed0", "train_Door_seed0"}
    suite = jobs["train_suite_seed0"].argv
    assert "experiment=libero_object" in suite and "experiment=robosuite_benchmark" not in suite
    assert not any(a.startswith("env.task=") for a in suite) and suite[-1] == "trainer.max_epochs=3"
    assert "env.task=Door" in jobs["train_Door_seed0"].argv
    evaluation = jobs["main_nominal_seed0_noise1_suite"]
    assert "tasks=[Lift,Stack]" in evaluation.argv and evaluation.after == ["train_suite_seed0"]
    assert evaluation.done.name == "metrics_suite.json"
    assert f"ckpt_path={tmp_path}/train/suite/seed0/checkpoints/epoch_039.ckpt" in evaluation.argv
    assert "tasks=[Door]" in jobs["main_nominal_seed0_noise1_Door"].argv
    with pytest.raises(ValueError, match=r"policy_tasks: \['other'\] are not among the policies"):
        dataclasses.replace(cfg, policy_tasks={"other": ["Lift"]})
    with pytest.raises(ValueError, match=r"tasks \['Door'\] are served by more than one policy"):
        dataclasses.replace(cfg, policy_tasks={"suite": ["Lift", "Stack", "Door"], "Door": ["Door"]})
    with pytest.raises(ValueError, match=r"checkpoint_band must be 0 <= low <= high <= 1"):
        dataclasses.replace(cfg, checkpoint_band=(0.9, 0.5))


def test_fixed_caps_are_reported_against_the_pilot_not_refused(tmp_path: Path) -> None:
    """LIBERO's caps are the suites' own (the authors' client), not fitted: a pilot success in their last
    10% is counted in the registration's cap table, where a fitted cap would be refused."""
    from vla.eval.records import write_episodes_csv
    from vla.registration import register

    block = tmp_path / "pilot" / "nominal" / "seed0" / "noise0"
    write_episodes_csv(
        episodes("Stack", "fixed_h16", [(True, 300), (True, 599), (False, 600)]), block / "Stack/episodes.csv"
    )
    part = {"strategies": ["fixed_h16"], "tasks": ["Stack"], "conditions": ["nominal"]}
    part.update(train_seeds=[0], noise_seeds=[0])
    parts = {
        "pilot": {**part, "seed_set": "pilot", "episodes": 3},
        "main": {**part, "seed_set": "main", "episodes": 4},
    }
    caps = {"Stack": 600}
    path = tmp_path / "preregistration.md"
    with pytest.raises(ValueError, match="Stack: cap 600"):
        register(tmp_path, {"parts": parts}, caps, path)
    register(tmp_path, {"parts": parts, "fixed_caps": True}, caps, path)
    assert "| Stack | 600 | 449.5 | 599 | 1 |" in path.read_text()


def test_near_cap_counts_lengths_in_the_steps_the_cap_counts() -> None:
    """A LIBERO episode's recorded length leaves out its 10 wait steps, which the suite's cap counts (a
    failure stops at 210 of 220): the last 10% of a cap of 220 is the last 22 steps with them, recorded
    lengths 189-210. A robosuite length is the whole episode (no wait steps): 91-100 of a cap of 100."""
    from vla.eval.caps import cap_steps, wait_steps

    assert (
        wait_steps("libero_spatial-8") == 10 and wait_steps("libero_10-3") == 10 and wait_steps("Lift") == 0
    )
    late = episodes("libero_spatial-8", "fixed_h16", [(True, 189), (True, 188), (False, 210)])
    assert [cap_steps(r) for r in late] == [199, 198, 220]
    report = check_caps(late, {"libero_spatial-8": 220}, strict=False)["libero_spatial-8"]
    assert report["near_cap"] == 1 and report["longest_success"] == 199  # 189 + 10 > 198; 188 + 10 is not
    robosuite = episodes("Lift", "fixed_h16", [(True, 91), (True, 90), (False, 100)])
    assert check_caps(robosuite, {"Lift": 100}, strict=False)["Lift"]["near_cap"] == 1


def test_a_libero_pilot_success_in_the_last_22_steps_with_its_wait_steps_is_censored(tmp_path: Path) -> None:
    from vla.eval.records import write_episodes_csv
    from vla.protocol import censored_pilots

    block = tmp_path / "pilot" / "nominal" / "seed0" / "noise0"
    task = "libero_spatial-8"
    write_episodes_csv(episodes(task, "fixed_h16", [(True, 120), (True, 195)]), block / task / "episodes.csv")
    parts = {"pilot": {"seed_set": "pilot"}, "main": {"seed_set": "main", "tasks": [task]}}
    (found,) = censored_pilots(tmp_path, parts, {task: 220})
    assert found["longest_success"] == 205 and found["cap"] == 220  # recorded 195, 10 wait steps before it


def test_the_unit_of_inference_is_registered_and_an_older_registration_means_pairs(tmp_path: Path) -> None:
    """A registration states its tests' unit of inference; one written before the setting (no key in its
    JSON) registered pair-level tests, so the same grid under the default shows no deviation, and a grid
    switched to task-level inference is a deviation."""
    registered = grid(tmp_path / "run")
    path = write_registration(grid_record(registered), tmp_path / "preregistration.md")
    text = path.read_text()
    assert "Unit of inference: pair (pairs within cells are the units" in text
    assert "**P1**: aac - fixed_h16 (stratified sign-flip, one cell per task)" in text
    design = read_registration(path)
    design.pop("unit_of_inference")
    start = text.index("```json\n") + len("```json\n")
    (tmp_path / "older.md").write_text(text[:start] + json.dumps(design, indent=1) + "\n```\n")
    assert "unit_of_inference" not in read_registration(tmp_path / "older.md")
    same = dataclasses.replace(registered, registration=str(tmp_path / "older.md"))
    assert grid_record(same)["deviations"] == []
    tasks = dataclasses.replace(same, unit_of_inference="task")
    assert grid_record(tasks)["deviations"] == ['unit_of_inference: registered "pair", ran "task"']
    task_text = write_registration(grid_record(tasks), tmp_path / "task.md").read_text()
    assert "Unit of inference: task (a claim across tasks" in task_text
    assert "the mean over tasks of each task's paired difference: sign-flip over task means" in task_text
    with pytest.raises(ValueError, match=r"benchmark unit_of_inference must be one of \['pair', 'task'\]"):
        dataclasses.replace(registered, unit_of_inference="cell")
