"""One RolloutConfig (issue #40 item 2): every field checked where it is made, its errors naming the key; the
rollout cap is max_steps / caps and the old names are refused with the new ones; the training callback,
evaluate and the benchmark's jobs build the same config from the same values."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from tests.conftest import CONFIG_DIR, compose_train
from vla.envs import EnvConfig
from vla.eval.rollout_config import RolloutConfig, pick, rollout_config
from vla.utils.build import build
from vla.utils.cli import check_renamed_keys

ROOT = Path(__file__).resolve().parents[2]


def compose_eval(overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose("evaluate", overrides=overrides)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"num_episodes": 0}, r"callbacks\.rollout_eval\.num_episodes must be a whole number >= 1, got 0"),
        ({"num_episodes": 2.5}, r"callbacks\.rollout_eval\.num_episodes must be a whole number >= 1"),
        ({"num_envs": 65}, r"callbacks\.rollout_eval\.num_envs=65 is more envs .* at most 64"),
        ({"subprocess": "yes"}, r"callbacks\.rollout_eval\.subprocess must be true or false, got 'yes'"),
        ({"progress": 1}, r"callbacks\.rollout_eval\.progress must be true or false, got 1"),
        ({"torch_threads": 0}, r"callbacks\.rollout_eval\.torch_threads must be a whole number >= 1"),
        ({"env_retries": -1}, r"callbacks\.rollout_eval\.env_retries must be a whole number >= 0"),
        ({"timeout_s": 0}, r"callbacks\.rollout_eval\.timeout_s must be a number of seconds > 0"),
        ({"seed": -2}, r"callbacks\.rollout_eval\.seed must be a whole number >= 0, got -2"),
        ({"noise_seed": -1}, r"callbacks\.rollout_eval\.noise_seed must be a whole number >= 0"),
        ({"max_steps": 0}, r"callbacks\.rollout_eval\.max_steps must be a whole number >= 1, got 0"),
        ({"caps": {"Lift": 0}}, r"callbacks\.rollout_eval\.caps\.Lift must be a whole number >= 1, got 0"),
        ({"caps": [120]}, r"callbacks\.rollout_eval\.caps must map tasks to rollout caps"),
        (
            {"tasks": ["Lift"], "caps": {"Stack": 9}},
            r"callbacks\.rollout_eval\.caps\.Stack: not among the evaluated tasks \['Lift'\]",
        ),
        ({"tasks": "Lift"}, r"callbacks\.rollout_eval\.tasks must be a list of task names"),
        ({"video_episodes": -1}, r"callbacks\.rollout_eval\.video_episodes must be a whole number >= 0"),
        (
            {"video_episodes": 1, "video_camera": None},
            r"callbacks\.rollout_eval\.video_camera must name a camera",
        ),
        ({"reference": 3}, r"callbacks\.rollout_eval\.reference must be a strategy's name or null"),
        (
            {"perturbation": {"displace_prob": 2.0}},
            r"callbacks\.rollout_eval\.perturbation: .*displace_prob must be in \[0, 1\]",
        ),
        (
            {"perturbation": {"displace": 1}},
            r"config 'callbacks\.rollout_eval\.perturbation' has unknown key",
        ),
        ({"episodes": 3}, r"config 'callbacks\.rollout_eval' has unknown key\(s\) \['episodes'\]"),
    ],
)
def test_each_bad_value_names_its_key(fields: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rollout_config(fields, "callbacks.rollout_eval")


def test_evaluate_s_keys_are_named_at_the_top_level() -> None:
    with pytest.raises(ValueError, match=r"^num_envs must be a whole number >= 1, got 0"):
        pick(compose_eval(["num_envs=0"]), "evaluate")
    with pytest.raises(ValueError, match=r"^caps\.Stack: not among the evaluated tasks \['Lift'\]"):
        RolloutConfig(caps={"Stack": 9}, where="evaluate").env_configs(EnvConfig(task="Lift"))


def test_caps_set_each_task_s_cap_over_max_steps() -> None:
    rollout = RolloutConfig(tasks=["Lift", "Stack"], max_steps=50, caps={"Stack": 90})
    assert [(c.task, c.max_steps) for c in rollout.env_configs(EnvConfig(task="Lift"))] == [
        ("Lift", 50),
        ("Stack", 90),
    ]
    assert [c.max_steps for c in RolloutConfig(caps={"Lift": 7}).env_configs(EnvConfig(task="Lift"))] == [7]
    own = EnvConfig(task="Lift", max_steps=33)  # the env's own cap
    assert RolloutConfig().env_configs(own)[0].max_steps == 33
    assert RolloutConfig(video_episodes=1).env_configs(EnvConfig(task="Lift"))[0].video_camera == "agentview"
    assert RolloutConfig().env_configs(EnvConfig(task="Lift"))[0].video_camera is None


@pytest.mark.parametrize(
    ("fields", "where", "match"),
    [
        (
            {"horizon": 20},
            "callbacks.rollout_eval",
            r"'callbacks\.rollout_eval\.horizon' is now 'callbacks\.rollout_eval\.max_steps' \(the rollout cap",
        ),
        (
            {"horizons": {"Lift": 20}},
            "evaluate",
            r"^evaluate: 'horizons' is now 'caps' \(per-task rollout caps\)",
        ),
        ({"horizon": 20}, "evaluate", r"^evaluate: 'horizon' is now 'max_steps'"),
    ],
)
def test_the_old_cap_keys_are_refused_with_the_new_name(fields: dict, where: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rollout_config(fields, where)


def test_the_old_cap_keys_are_refused_in_configs_and_on_the_command_line(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^evaluate: 'horizons' is now 'caps'"):
        pick(compose_eval(["+horizons={Lift: 20}"]), "evaluate")
    cfg = compose_train(["+callbacks.rollout_eval.horizon=20"], tmp_path)  # an old experiment file's key
    with pytest.raises(
        ValueError, match=r"'callbacks\.rollout_eval\.horizon' is now 'callbacks\.rollout_eval\."
    ):
        build(cfg.callbacks.rollout_eval, "callbacks.rollout_eval")
    with pytest.raises(SystemExit, match=r"^evaluate: 'horizons' is now 'caps' \(per-task rollout caps\)"):
        check_renamed_keys(["ckpt_path=x", "horizons={Lift:120}"], "evaluate")
    with pytest.raises(SystemExit, match=r"^train: 'callbacks\.rollout_eval\.horizon' is now 'callbacks\."):
        check_renamed_keys(["callbacks.rollout_eval.horizon=20"], "train")
    check_renamed_keys(["model.policy.horizon=8", "data.horizon=8"], "train")  # the chunk length keeps it
    out = subprocess.run(
        [sys.executable, "scripts/evaluate.py", "ckpt_path=x.ckpt", "horizon=120"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1 and "evaluate: 'horizon' is now 'max_steps'" in out.stderr


VALUES = {
    "num_episodes": 3,
    "tasks": "[Lift,Stack]",
    "num_envs": 2,
    "subprocess": "true",
    "torch_threads": 2,
    "env_retries": 1,
    "timeout_s": 30.0,
    "seed": 7,
    "noise_seed": 4,
    "max_steps": 60,
    "caps": "{Stack: 90}",
    "perturbation": "{displace_prob: 1.0}",
    "reference": "fixed",
    "video_episodes": 1,
    "progress": "false",
}


def test_the_callback_and_evaluate_build_the_same_rollout_from_the_same_values(tmp_path: Path) -> None:
    train = compose_train(
        ["strategy=[fixed,aac]", *(f"callbacks.rollout_eval.{k}={v}" for k, v in VALUES.items())], tmp_path
    )
    callback = build(train.callbacks.rollout_eval, "callbacks.rollout_eval")
    evaluate = compose_eval(["strategy=[fixed,aac]", *(f"{k}={v}" for k, v in VALUES.items())])
    rollout = pick(evaluate, "evaluate")
    assert callback.rollout == rollout
    assert rollout.caps == {"Stack": 90} and rollout.timeout_s == 30.0 and rollout.env_retries == 1
    assert callback.env_cfgs == rollout.env_configs(EnvConfig.from_config(evaluate.env))
    assert [(c.task, c.max_steps) for c in callback.env_cfgs] == [("Lift", 60), ("Stack", 90)]
    assert callback.evaluator.rollout is callback.rollout
    # and the defaults differ only where the callback says so: its seed is the training seed, and it films
    plain = compose_train(["seed=5"], tmp_path).callbacks.rollout_eval
    defaults = rollout_config({k: v for k, v in plain.items() if k in VALUES or k == "video_camera"}, "cb")
    assert defaults == RolloutConfig(seed=5, video_episodes=2)
    assert pick(compose_eval([]), "evaluate") == RolloutConfig()


def test_a_perturbation_given_as_a_config_keeps_the_fields_it_had_before_the_instruction_shift() -> None:
    from vla.envs.perturb import PerturbationConfig

    before = {"init_range_scale", "displace_prob", "displace_distance", "displace_window"}
    before |= {"displace_only_if_free", "obs_noise_std"}  # the fields when evaluation keys were made
    nominal = RolloutConfig(perturbation=PerturbationConfig(displace_prob=0.5)).outcome()["perturbation"]
    assert set(nominal) == before and nominal["displace_prob"] == 0.5
    wrong = RolloutConfig(perturbation=PerturbationConfig(instruction_shift=1)).outcome()["perturbation"]
    assert wrong["instruction_shift"] == 1
