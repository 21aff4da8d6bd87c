"""LIBERO end to end on this CPU: the pixel recipe (experiment=libero_spatial_vision: two cameras, the
frozen MobileNetV2 + MiniLM, the DiT head) collects demos with its scripted expert, trains briefly and
rolls out 2 episodes; and the low-dim recipe exports its demos as a LeRobotDataset. Slow: rendering two
cameras runs at a few steps per second here (`make test-all`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import compose_train
from tests.helpers import RunIf
from vla.train import train

pytestmark = [pytest.mark.slow, RunIf(libero=True)]


def test_the_pixel_recipe_trains_and_rolls_out(tmp_path: Path) -> None:
    cfg = compose_train(
        [
            "experiment=libero_spatial_vision",
            "data.tasks=[libero_spatial-0]",
            "callbacks.rollout_eval.tasks=[libero_spatial-0]",
            "data.num_demos=2",
            "data.collect.workers=1",
            "data.val_fraction=0.5",
            "env.image_size=64",
            "model.policy.encoder.image_size=64",
            "trainer.max_epochs=1",
            "+trainer.limit_train_batches=2",
            "callbacks.rollout_eval.num_episodes=2",
            "callbacks.rollout_eval.num_envs=2",
            "callbacks.rollout_eval.every_n_epochs=1",
            "callbacks.rollout_eval.max_steps=40",
            "callbacks.rollout_eval.video_episodes=0",
            "callbacks.rollout_eval.progress=false",
            "logger=[csv]",
            f"paths.data_dir={tmp_path / 'data'}",
        ],
        tmp_path,
    )
    metrics = train(cfg)
    assert metrics["train/loss"] > 0
    assert 0.0 <= metrics["val/libero_spatial-0/fixed/success_rate"] <= 1.0
    assert list((tmp_path / "data" / "demos").glob("libero_spatial-0_cameras64.hdf5"))


def test_libero_demos_export_as_a_lerobot_dataset(tmp_path: Path) -> None:
    from vla.data.collect import CollectConfig, collect_demos
    from vla.data.hdf5 import read_dataset
    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot
    from vla.envs import EnvConfig

    out = tmp_path / "libero_object-0.hdf5"
    collect_demos(CollectConfig(env=EnvConfig(task="libero_object-0"), num_demos=2, out_path=str(out)), False)
    episodes = read_dataset(out)
    assert all(
        ep.attrs["instruction"] == "pick up the alphabet soup and place it in the basket" for ep in episodes
    )
    keys = ["robot0_eef_pos", "robot0_eef_axisangle", "robot0_gripper_qpos", "object-state"]
    root = export_lerobot(episodes, tmp_path / "lerobot", episodes[0].attrs["instruction"], state_keys=keys)
    back, _ = import_lerobot(root)
    assert [len(e) for e in back] == [len(e) for e in episodes]
