"""The LightningModule: flow-matching loss, optimizer and schedule from config, checkpoint payload and the
checkpoint's record of what made it (datasets' fingerprints, training config and command, commit)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

import lightning as L
import torch

from vla.data.hdf5 import cite_dataset
from vla.inference.aac import calibrate_alpha
from vla.models.encoders import build_encoder
from vla.persist.checkpoint import write_entries
from vla.policy import FlowPolicy, PolicyConfig
from vla.utils.config import build_dataclass
from vla.utils.fingerprint import code_version, digest_json, portable_argv, portable_tree


def cosine_with_warmup(step: int, total: int, warmup: int, min_ratio: float = 0.0) -> float:
    if step < warmup:
        return (step + 1) / max(1, warmup)
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


def warmup_cosine_schedule(
    optimizer: torch.optim.Optimizer, total_steps: int, warmup_ratio: float = 0.05, min_lr_ratio: float = 0.0
) -> torch.optim.lr_scheduler.LambdaLR:
    """GR00T's schedule: linear warmup over `warmup_ratio` of the steps, then cosine decay to `min_lr_ratio`."""
    if not 0 <= warmup_ratio < 1:
        raise ValueError(f"warmup_ratio must be in [0, 1), got {warmup_ratio}")
    if not 0 <= min_lr_ratio <= 1:
        raise ValueError(f"min_lr_ratio must be in [0, 1], got {min_lr_ratio}")
    warmup = int(warmup_ratio * total_steps)
    return torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: cosine_with_warmup(step, total_steps, warmup, min_lr_ratio)
    )


# GR00T's fine-tuning recipe; configs/model/*.yaml set the same through `optimizer` / `scheduler`
DEFAULT_OPTIMIZER = partial(torch.optim.AdamW, lr=1e-4, betas=(0.95, 0.999), weight_decay=1e-5)
DEFAULT_SCHEDULER = partial(warmup_cosine_schedule, warmup_ratio=0.05)


def _check_builds(factory: Callable, where: str, *args, **kwargs) -> None:
    """Build once on a dummy parameter, so that a bad value fails at start-up naming the config key."""
    try:
        factory(*args, **kwargs)
    except (TypeError, ValueError) as err:
        raise ValueError(f"config '{where}' could not be built: {err}") from None


def strategy_metadata(chunks: torch.Tensor) -> dict[str, float]:
    """What inference strategies calibrate on the training chunks [C, H, D] (raw): AAC's `alpha: auto`, the
    demos' p90 motion bound (7-D single-arm actions only). Saved in the checkpoint beside the weights."""
    if chunks.shape[-1] != 7 or not len(chunks):
        return {}
    return {"aac_alpha": float(calibrate_alpha(chunks))}


def describe_factory(factory: Callable) -> dict:
    """An optimizer or scheduler partial as data: its target's dotted name and its arguments."""
    func = getattr(factory, "func", factory)
    name = f"{getattr(func, '__module__', '')}.{getattr(func, '__qualname__', type(func).__name__)}"
    return {"target": name, "args": list(getattr(factory, "args", ())), **getattr(factory, "keywords", {})}


def hydra_run() -> dict:
    """The command and composed config of the scripts/train.py run in progress (Hydra's overrides and its
    saved .hydra/config.yaml, unresolved: interpolations keep paths clone-independent); {} outside Hydra."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from omegaconf import OmegaConf
    except ImportError:
        return {}
    if not HydraConfig.initialized():
        return {}
    hydra = HydraConfig.get()
    out = {"command": portable_argv(["python", "scripts/train.py", *hydra.overrides.task])}
    run_dir, subdir = OmegaConf.select(hydra, "runtime.output_dir"), OmegaConf.select(hydra, "output_subdir")
    saved = Path(run_dir) / subdir / "config.yaml" if run_dir and subdir else None
    if saved is not None and saved.is_file():
        config = portable_tree(OmegaConf.to_container(OmegaConf.load(saved), resolve=False))
        out |= {"config": config, "config_digest": digest_json(config)}
    return out


def training_record(module: VLALitModule) -> dict:
    """What a checkpoint records of the run that made it: the datasets it trained on (`cite_dataset`),
    the training config (the module's settings, the data config and, under scripts/train.py, the command
    and composed config) and the commit of the code (`vla.utils.fingerprint.code_version`)."""
    datamodule = module.trainer.datamodule
    data_cfg = getattr(datamodule, "cfg", None)
    used = getattr(data_cfg, "num_demos", None)
    datasets = [cite_dataset(path, task, used) for task, path in getattr(datamodule, "dataset_paths", [])]
    training = {
        "seed": module.seed,
        "ema_decay": module.ema_decay,
        "optimizer": describe_factory(module.optimizer_factory),
        "scheduler": describe_factory(module.scheduler_factory),
        "data": portable_tree(dataclasses.asdict(data_cfg)) if dataclasses.is_dataclass(data_cfg) else None,
        **hydra_run(),
    }
    record = {"datasets": datasets, "training": training, "code": code_version()}
    return json.loads(json.dumps(record, default=str))  # plain data: read back with weights_only=True


class VLALitModule(L.LightningModule):
    """The policy is built in `setup` because its input dims and normalizer come from the data."""

    def __init__(
        self,
        policy: PolicyConfig | dict,
        optimizer: Callable[..., torch.optim.Optimizer] | None = None,
        scheduler: Callable[..., torch.optim.lr_scheduler.LRScheduler] | None = None,
        ema_decay: float | None = None,
        seed: int = 0,
    ) -> None:
        """`optimizer(params)` and `scheduler(optimizer, total_steps=...)` are partials (Hydra `_partial_:
        true`), checked here on a dummy parameter; None is GR00T's AdamW and warmup-cosine schedule."""
        super().__init__()
        self.policy_cfg = build_dataclass(PolicyConfig, policy, "model.policy")
        self.optimizer_factory = optimizer or DEFAULT_OPTIMIZER
        self.scheduler_factory = scheduler or DEFAULT_SCHEDULER
        dummy = [torch.nn.Parameter(torch.zeros(1))]
        _check_builds(self.optimizer_factory, "model.optimizer", dummy)
        _check_builds(
            self.scheduler_factory, "model.scheduler", torch.optim.SGD(dummy, lr=1.0), total_steps=10
        )
        if ema_decay is not None and not 0.0 < ema_decay < 1.0:
            raise ValueError(f"model.ema_decay must be in (0, 1) or null, got {ema_decay}")
        self.ema_decay = ema_decay
        self.seed = seed
        self.policy: FlowPolicy | None = None
        self.ema: torch.optim.swa_utils.AveragedModel | None = None
        self.provenance: dict | None = None  # training_record, once the data is known

    def setup(self, stage: str) -> None:
        if self.policy is not None:
            return
        encoder = build_encoder(self.policy_cfg.encoder) if self.policy_cfg.encoder is not None else None
        inputs = self.trainer.datamodule.model_inputs(encoder)  # the one call that takes from the data
        self.policy = FlowPolicy(self.policy_cfg, inputs.spec, encoder=encoder)
        self.policy.fit_normalizers(inputs.states, inputs.actions)
        self.policy.strategy_metadata = strategy_metadata(inputs.chunks)
        self.provenance = training_record(self)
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
        opt = self.optimizer_factory(self.policy.trainable_parameters())
        total = max(1, int(self.trainer.estimated_stepping_batches))
        sched = self.scheduler_factory(opt, total_steps=total)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        write_entries(checkpoint, self.policy, self.provenance)  # the payload save_pretrained writes too
