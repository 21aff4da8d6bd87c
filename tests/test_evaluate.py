"""scripts/evaluate.py's job: paired results independent of the env count, resumable, with artifacts."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from tests.conftest import CONFIG_DIR
from vla.eval.records import read_episodes_csv
from vla.evaluate import evaluate

KEYS = ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]


@pytest.fixture(scope="module")
def checkpoint(tiny_checkpoint: Path) -> Path:
    return tiny_checkpoint


def compose_eval(overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("evaluate", overrides=overrides)
    return cfg


def run(checkpoint: Path, out: Path, *extra: str) -> dict:
    cfg = compose_eval(
        [
            f"ckpt_path={checkpoint}",
            "num_episodes=3",
            "max_steps=12",
            "strategy=[fixed,fixed_short,aac]",
            "strategies.aac.num_samples=4",
            *extra,
        ]
    )
    with open_dict(cfg):
        cfg.output_dir = str(out)
        cfg.paths.root_dir = str(out)
    return evaluate(cfg)


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_results_do_not_depend_on_env_count_and_resume(checkpoint: Path, tmp_path: Path) -> None:
    one = run(checkpoint, tmp_path / "one", "num_envs=1")
    two = run(checkpoint, tmp_path / "two", "num_envs=2", "subprocess=true")
    timing = lambda m: {k: v for k, v in m.items() if not k.endswith("ms_per_inference")}  # noqa: E731
    # integer outcomes exactly; float metrics (means, intervals) to float tolerance
    assert timing(one) == pytest.approx(timing(two), rel=1e-9, abs=1e-12)
    a = read_episodes_csv(tmp_path / "one" / "Lift" / "episodes.csv")
    b = read_episodes_csv(tmp_path / "two" / "Lift" / "episodes.csv")
    assert [(r.strategy, r.seed, r.success, r.length) for r in a] == [
        (r.strategy, r.seed, r.success, r.length) for r in b
    ]
    parts = list((tmp_path / "one" / "partial").rglob("Lift__*.json"))
    assert len(parts) == 3
    (tmp_path / "one" / "partial").joinpath(
        parts[0].parent.name, "Lift__aac.json"
    ).unlink()  # an interruption
    again = run(checkpoint, tmp_path / "one", "num_envs=1")
    assert timing(again) == pytest.approx(timing(one), rel=1e-9, abs=1e-12)
    table = (tmp_path / "one" / "Lift" / "success.md").read_text()
    assert all(name in table for name in ("fixed", "fixed_h4", "aac", "McNemar"))


def test_missing_checkpoint_is_named(tmp_path: Path) -> None:
    cfg = compose_eval([f"ckpt_path={tmp_path / 'nope.ckpt'}"])
    with pytest.raises(FileNotFoundError, match=r"nope\.ckpt"):
        evaluate(cfg)


def test_the_resume_key_follows_the_checkpoints_bytes_not_its_mtime(tmp_path: Path) -> None:
    import os

    from vla.evaluate import evaluation_key

    ckpt = tmp_path / "epoch_029.ckpt"
    ckpt.write_bytes(b"weights v1")
    cfg = compose_eval([f"ckpt_path={ckpt}"])
    key = evaluation_key(cfg)
    os.utime(ckpt, ns=(0, 123))  # retrained to the same bytes (a fresh clone)
    assert evaluation_key(cfg) == key
    ckpt.write_bytes(b"weights v2")
    assert evaluation_key(cfg) != key
    pretrained = tmp_path / "pretrained"
    pretrained.mkdir()
    (pretrained / "config.json").write_text("{}")
    cfg = compose_eval([f"ckpt_path={pretrained}"])
    key = evaluation_key(cfg)
    (pretrained / "model.safetensors").write_bytes(b"w")
    assert evaluation_key(cfg) != key
