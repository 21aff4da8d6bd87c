"""Resuming from `last.ckpt` continues exactly (optimizer, schedule, data order, noise); EMA weights."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from functools import partial
from pathlib import Path

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import open_dict

from tests.conftest import compose_train
from vla.checkpoint import load_policy
from vla.data.datamodule import DemoDataModule
from vla.eval.records import read_records_csv
from vla.lit_module import VLALitModule
from vla.train import resolve_ckpt_path

KEYS = ["eef_pos", "gripper_qpos", "object_state"]


def make(dataset: Path, ema: float | None = None) -> tuple[VLALitModule, DemoDataModule]:
    dm = DemoDataModule(
        dataset_path=str(dataset), obs_keys=KEYS, horizon=8, num_demos=4, batch_size=32, val_fraction=0.25
    )
    module = VLALitModule(
        policy={"state_keys": KEYS, "horizon": 8, "head": {"hidden_dim": 64}},
        optimizer=partial(torch.optim.AdamW, lr=1e-3),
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


# A real interruption: scripts/train.py SIGKILLed, then `ckpt_path=last` -------------------------------------
ROOT = Path(__file__).resolve().parents[1]


def tiny_run(demos: Path) -> list[str]:
    """Overrides for a 3-epoch run on 4 demos with BID rollouts every epoch and its weak policy at epoch 1."""
    return [
        f"data.dataset_path={demos}",
        "data.num_demos=4",
        "data.batch_size=64",
        "model.policy.head.hidden_dim=32",
        "strategy=[bid]",
        "strategies.bid.num_samples=3",
        "trainer.max_epochs=3",
        "callbacks.weak_checkpoint.epoch=1",
        "callbacks.rollout_eval.every_n_epochs=1",
        "callbacks.rollout_eval.num_episodes=1",
        "callbacks.rollout_eval.num_envs=1",
        "callbacks.rollout_eval.max_steps=8",
        "callbacks.rollout_eval.video_episodes=0",
        "callbacks.rollout_eval.progress=false",
        "callbacks.progress=null",
        "logger=[csv]",
    ]


def train_script(root: Path, demos: Path, *extra: str) -> subprocess.CompletedProcess:
    args = [*tiny_run(demos), *extra]
    env = {**os.environ, "VLA_ROOT": str(root), "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "scripts/train.py", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_a_killed_run_resumes_with_bids_weak_policy(lift_demos: Path, tmp_path: Path) -> None:
    killed = train_script(
        tmp_path,
        lift_demos,
        "+callbacks.kill._target_=tests.kill_callback.SigkillAtEpoch",
        "+callbacks.kill.epoch=2",
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    (first,) = (tmp_path / "outputs" / "train" / "runs").iterdir()
    assert (first / "checkpoints" / "weak.ckpt").exists() and (first / "checkpoints" / "last.ckpt").exists()

    resumed = train_script(tmp_path, lift_demos, "ckpt_path=last")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resuming from {first / 'checkpoints' / 'last.ckpt'}" in resumed.stdout
    second = next(p for p in (tmp_path / "outputs" / "train" / "runs").iterdir() if p != first)
    assert (second / "checkpoints" / "weak.ckpt").exists()  # carried into the new run directory
    assert not (second / "rollouts" / "epoch_001").exists()  # epochs 0-1 ran before the kill
    records = read_records_csv(second / "rollouts" / "epoch_002" / "Lift" / "records.csv")["bid"]
    assert records and all(r.extra["forward_contrast"] and r.num_samples == 6 for r in records)

    # `last` never resumes a run of another config: a different seed is refused, naming both
    with pytest.raises(ValueError, match=r"differs in \['seed'\]"):
        cfg = compose_train([*tiny_run(lift_demos), "seed=1"], tmp_path)
        with open_dict(cfg):
            cfg.paths.log_dir = str(tmp_path / "outputs")
        resolve_ckpt_path("last", cfg)
