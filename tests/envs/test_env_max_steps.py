"""The env's rollout cap is `env.max_steps` (issue #40): `horizon` is the chunk length only. Input that
still says `env.horizon` is refused naming `max_steps`; a node saved before (a run's config, a collection's
manifest) reads as before, and evaluation keys, run identities and manifests hash the same bytes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf, open_dict

from tests.conftest import compose_train
from tests.envs.test_env_kinds import REMOTE, ROOT, compose_config
from vla.envs import EnvConfig, RobosuiteConfig, env_config
from vla.envs.config import from_record, identity
from vla.utils.cli import check_renamed_keys
from vla.utils.fingerprint import digest_json


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["env.max_steps=150", "strategy=[fixed]", "num_episodes=5"], "27527b68c5ec"),
        (["env=libero", "env.max_steps=300", "strategy=[fixed]", "seed=-1"], "89fff08a7e8a"),
        (["strategy=[fixed,aac]", "num_episodes=5"], "0658dba66a88"),
    ],
)
def test_an_evaluation_with_its_own_env_cap_keeps_its_key(overrides: list[str], key: str) -> None:
    """Keys computed at d9274e5 with `env.horizon=150` / `env.horizon=300` (and the env's null cap): a
    resumed evaluation still finds its partial results."""
    from vla.evaluate import evaluation_key

    assert evaluation_key(compose_config("evaluate", overrides), remote=REMOTE) == key


@pytest.mark.parametrize(
    ("env", "digest"),
    [
        ({"task": "Lift"}, "e9c32da31653b89abe5b2d129665df2321f95ca5c676531bc2aac2afcac3f23a"),
        (
            {"task": "Lift", "max_steps": 120},
            "917b50dc3237eb43f2e840455d754826c8b435fd639b8108afdc1dc7c3739d8f",
        ),
        (
            {"kind": "libero", "task": "libero_goal-2", "max_steps": 250},
            "5bcadb20c75a6d8aa591028cca6759cb0cfab2c821358dd0ab027a3b29cc8916",
        ),
    ],
)
def test_a_collection_s_manifest_hashes_as_before(env: dict, digest: str) -> None:
    """The config hash every shard records (`CollectConfig.manifest`, computed at d9274e5 with the cap as
    `horizon`): a collection resumes from the shards it wrote before the rename."""
    from vla.data.collect import CollectConfig

    manifest = CollectConfig(env=env).manifest()
    assert digest_json(manifest) == digest and manifest["env"]["horizon"] == env.get("max_steps")


def test_a_run_saved_with_the_old_cap_is_resumed_by_the_same_config(tmp_path: Path) -> None:
    from vla.train import _run_identity

    cfg = compose_train(["env.max_steps=90"], tmp_path)
    saved = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))  # its .hydra/config.yaml then
    with open_dict(saved):
        saved.env["horizon"] = saved.env.pop("max_steps")
        del saved.env["kind"]
    assert _run_identity(saved) == _run_identity(cfg)
    assert _run_identity(compose_train(["env.max_steps=91"], tmp_path)) != _run_identity(cfg)
    assert identity({"kind": "robosuite", "task": "Lift", "max_steps": 9}) == {"task": "Lift", "horizon": 9}


def test_a_saved_node_maps_and_user_input_is_refused_naming_max_steps(tmp_path: Path) -> None:
    old = {"task": "Stack", "horizon": 50}  # a node written before the rename
    assert env_config(from_record(old)) == RobosuiteConfig(task="Stack", max_steps=50)
    assert RobosuiteConfig(task="Stack", max_steps=50).cap == 50 and RobosuiteConfig(task="Stack").cap == 400
    message = r"'env\.horizon' is now 'env\.max_steps' \(the rollout cap; horizon is the chunk length\)"
    with pytest.raises(ValueError, match=message):
        env_config(old)
    with pytest.raises(ValueError, match=message):
        EnvConfig(task="Lift", horizon=5)
    with pytest.raises(ValueError, match=r"'collect\.env\.horizon' is now 'collect\.env\.max_steps'"):
        env_config(old, "collect.env")
    with pytest.raises(ValueError, match=message):  # an experiment file's or a +override's key
        env_config(compose_train(["+env.horizon=20"], tmp_path).env, "env")
    for script in ("train", "evaluate", "collect_demos"):
        with pytest.raises(SystemExit, match=rf"^{script}: 'env\.horizon' is now 'env\.max_steps'"):
            check_renamed_keys(["env.horizon=20"], script)
    with pytest.raises(SystemExit, match=r"'data\.collect\.env\.horizon' is now 'data\.collect\.env\.max_st"):
        check_renamed_keys(["data.collect.env.horizon=20"], "train")
    check_renamed_keys(["env.max_steps=20", "model.policy.horizon=8"], "train")


def test_the_gym_env_and_the_robot_client_take_max_steps() -> None:
    from vla.envs.gym import VLAEnv

    with pytest.raises(TypeError, match=r"horizon= is now max_steps="):
        VLAEnv("Lift", horizon=10)
    out = subprocess.run(
        [sys.executable, "scripts/robot_client.py", "--horizon", "10"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and "--horizon is now --max-steps" in out.stderr


def test_the_env_configs_say_max_steps() -> None:
    for path in sorted((ROOT / "configs" / "env").glob("*.yaml")):
        node = OmegaConf.load(path)
        assert "horizon" not in node, f"{path.name} still names the cap horizon"
    assert compose_config("evaluate", ["env=libero"]).env.max_steps is None
