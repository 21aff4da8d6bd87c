"""Shared fixtures: a tiny demo dataset collected once per session, composed configs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

CONFIG_DIR = str(Path(__file__).resolve().parents[1] / "configs")

# float32 results computed along different paths (batch size, thread count, folding, CPU vendor, device)
# agree to about 1e-6 relative, not bit for bit: 1.85e-6 apart (1e-3 relative on a tiny value) was seen
# on an Intel Xeon where the AMD CI machine was exact. Tests that compare such results use this.
F32_TOL = {"rtol": 1e-4, "atol": 1e-5}


def fit_briefly(module, datamodule, root: Path, max_steps: int):
    """Train `module` for a few steps, silently and without validation or checkpoints; the trainer."""
    import lightning as L

    trainer = L.Trainer(
        max_steps=max_steps,
        logger=False,
        enable_progress_bar=False,
        enable_checkpointing=False,
        default_root_dir=root,
        limit_val_batches=0,
    )
    trainer.fit(module, datamodule=datamodule)
    return trainer


@pytest.fixture(scope="session")
def lift_demos(tmp_path_factory) -> Path:
    """Four Lift expert demos (robomimic layout), shared by the tests that need real data."""
    from vla.data.collect import CollectConfig, collect_demos
    from vla.envs import EnvConfig

    out = tmp_path_factory.mktemp("demos") / "Lift.hdf5"
    collect_demos(CollectConfig(env=EnvConfig(task="Lift"), num_demos=4, out_path=str(out)), progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_checkpoint(lift_demos: Path, tmp_path_factory) -> Path:
    """A vla checkpoint of a tiny Lift policy after two training steps (weights barely trained)."""
    from vla.data.datamodule import DemoDataModule
    from vla.lit_module import VLALitModule

    keys = ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]
    root = tmp_path_factory.mktemp("ckpt")
    dm = DemoDataModule(dataset_path=str(lift_demos), obs_keys=keys, horizon=16, num_demos=4, batch_size=64)
    module = VLALitModule(policy={"state_keys": keys, "head": {"hidden_dim": 32}})
    trainer = fit_briefly(module, dm, root, 2)
    trainer.save_checkpoint(root / "last.ckpt")
    return root / "last.ckpt"


def compose_train(overrides: list[str], root: Path):
    """Compose configs/train.yaml as scripts/train.py would, with outputs under `root`."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
        HydraConfig().set_config(cfg)
        with open_dict(cfg):
            cfg.paths.root_dir = str(root)
            cfg.paths.output_dir = str(root / "run")
            del cfg["hydra"]
    return cfg
