"""Resuming from `last.ckpt` continues exactly (optimizer, schedule, data order, noise); EMA weights."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint

from vla.checkpoint import load_policy
from vla.data.datamodule import DemoDataModule
from vla.lit_module import VLALitModule

KEYS = ["robot0_eef_pos", "robot0_gripper_qpos", "object-state"]


def make(dataset: Path, ema: float | None = None) -> tuple[VLALitModule, DemoDataModule]:
    dm = DemoDataModule(
        dataset_path=str(dataset), obs_keys=KEYS, horizon=8, num_demos=4, batch_size=32, val_fraction=0.25
    )
    module = VLALitModule(
        policy={"state_keys": KEYS, "horizon": 8, "head": {"hidden_dim": 64}},
        optim={"lr": 1e-3},
        ema_decay=ema,
    )
    return module, dm


class StopAfter(L.Callback):
    """An interruption after `epochs` epochs of a longer run (the schedule still spans the whole run)."""

    def __init__(self, epochs: int) -> None:
        self.epochs = epochs

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.current_epoch + 1 >= self.epochs:
            trainer.should_stop = True


def trainer(root: Path, epochs: int, stop_after: int | None = None) -> L.Trainer:
    callbacks = [ModelCheckpoint(dirpath=root, save_last=True, save_top_k=0)]
    if stop_after:
        callbacks.append(StopAfter(stop_after))
    return L.Trainer(
        max_epochs=epochs,
        logger=False,
        enable_progress_bar=False,
        default_root_dir=root,
        callbacks=callbacks,
        num_sanity_val_steps=0,
        deterministic=True,
    )


def test_resume_matches_an_uninterrupted_run(lift_demos: Path, tmp_path: Path) -> None:
    L.seed_everything(0)
    straight, dm = make(lift_demos)
    trainer(tmp_path / "a", 3).fit(straight, datamodule=dm)

    L.seed_everything(0)
    first, dm = make(lift_demos)
    interrupted = trainer(tmp_path / "b", 3, stop_after=2)
    interrupted.fit(first, datamodule=dm)
    assert interrupted.current_epoch == 2
    L.seed_everything(123)  # a different global RNG state must not matter
    resumed, dm = make(lift_demos)
    t = trainer(tmp_path / "b", 3)
    t.fit(resumed, datamodule=dm, ckpt_path=str(tmp_path / "b" / "last.ckpt"))
    assert t.global_step == 3 * len(dm.train_dataloader())
    for (name, a), b in zip(
        straight.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=name)


def test_ema_weights_are_used_and_saved(lift_demos: Path, tmp_path: Path) -> None:
    module, dm = make(lift_demos, ema=0.9)
    t = trainer(tmp_path, 2)
    t.fit(module, datamodule=dm)
    assert module.eval_policy is module.ema.module
    raw, ema = module.policy.head.net[0].weight, module.ema.module.head.net[0].weight
    assert not torch.allclose(raw, ema)
    loaded = load_policy(tmp_path / "last.ckpt")
    torch.testing.assert_close(loaded.head.net[0].weight, ema)
