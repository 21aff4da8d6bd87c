"""The LightningModule: flow-matching loss, AdamW + cosine schedule with warmup, checkpoint payload."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import lightning as L
import torch

from vla.checkpoint import CHECKPOINT_KEY
from vla.policy import FlowPolicy, PolicyConfig
from vla.utils.config import build_dataclass


@dataclass
class OptimConfig:
    lr: float = 1e-4
    weight_decay: float = 1e-5
    betas: tuple[float, float] = (0.95, 0.999)  # GR00T's fine-tuning recipe
    warmup_ratio: float = 0.05
    min_lr_ratio: float = 0.0

    def __post_init__(self) -> None:
        self.betas = tuple(self.betas)
        if self.lr <= 0:
            raise ValueError(f"optim.lr must be > 0, got {self.lr}")
        if not 0 <= self.warmup_ratio < 1:
            raise ValueError(f"optim.warmup_ratio must be in [0, 1), got {self.warmup_ratio}")
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            raise ValueError(f"optim.betas must be two numbers in [0, 1), got {self.betas}")


def cosine_with_warmup(step: int, total: int, warmup: int, min_ratio: float = 0.0) -> float:
    if step < warmup:
        return (step + 1) / max(1, warmup)
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


class VLALitModule(L.LightningModule):
    """The policy is built in `setup` because its input dims and normalizer come from the data."""

    def __init__(
        self,
        policy: PolicyConfig | dict,
        optim: OptimConfig | dict | None = None,
        ema_decay: float | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.policy_cfg = build_dataclass(PolicyConfig, policy, "model.policy")
        self.optim_cfg = build_dataclass(OptimConfig, optim, "model.optim")
        if ema_decay is not None and not 0.0 < ema_decay < 1.0:
            raise ValueError(f"model.ema_decay must be in (0, 1) or null, got {ema_decay}")
        self.ema_decay = ema_decay
        self.seed = seed
        self.policy: FlowPolicy | None = None
        self.ema: torch.optim.swa_utils.AveragedModel | None = None

    def setup(self, stage: str) -> None:
        if self.policy is not None:
            return
        dm = self.trainer.datamodule
        dm.setup(stage)
        self.policy = FlowPolicy(self.policy_cfg, dm.spec)
        if self.policy.encoder is not None:
            dm.attach_encoder(self.policy.encoder)
        states, actions = dm.normalization_data()
        full = dm.train_set.masks.all(dim=1)  # chunks that do not run past the episode end
        self.policy.fit_normalizers(states, actions, dm.train_set.actions[full])
        if self.ema_decay is not None:
            from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

            self.ema = AveragedModel(
                self.policy, multi_avg_fn=get_ema_multi_avg_fn(self.ema_decay), use_buffers=True
            )

    @property
    def eval_policy(self) -> FlowPolicy:
        """The policy that rollouts and checkpoints' users get: the EMA weights when enabled."""
        return self.ema.module if self.ema is not None else self.policy

    def on_train_batch_end(self, outputs, batch, batch_idx: int) -> None:
        if self.ema is not None:
            self.ema.update_parameters(self.policy)

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        # noise and flow times are a function of the step: a resumed run continues exactly
        gen = torch.Generator(device=batch["actions"].device).manual_seed(
            1_000_003 * self.seed + self.global_step
        )
        loss = self.policy.compute_loss(batch, generator=gen)
        self.log(
            "train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=len(batch["actions"])
        )
        return loss

    def validation_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        gen = torch.Generator(device=batch["actions"].device).manual_seed(batch_idx)
        loss = self.eval_policy.compute_loss(batch, generator=gen)  # fixed noise: comparable across epochs
        self.log("val/loss", loss, prog_bar=True, on_epoch=True, batch_size=len(batch["actions"]))
        return loss

    def configure_optimizers(self):
        cfg = self.optim_cfg
        opt = torch.optim.AdamW(
            self.policy.parameters(), lr=cfg.lr, betas=cfg.betas, weight_decay=cfg.weight_decay
        )
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warmup = int(cfg.warmup_ratio * total)
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda step: cosine_with_warmup(step, total, warmup, cfg.min_lr_ratio)
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        payload = {**self.policy.export_config(), "optim": asdict(self.optim_cfg)}
        if self.policy.encoder is not None:  # to detect a changed local model folder at load time
            payload["encoder_spec"] = self.policy.encoder.spec()
        checkpoint[CHECKPOINT_KEY] = payload
