"""Rollouts in robosuite during validation: every n epochs, n seeded episodes per task and strategy.

Every strategy runs on the same initial states (paired), envs are built lazily on first use and
shared by all strategies, the sanity check is skipped. Logged per task and strategy under
`val/<task>/<strategy>/...`: success rate with its Wilson 95% interval, the paired comparison
against a reference strategy (discordant pairs, exact McNemar p), mean episode length, model samples
per episode, mean executed chunk size, ms per inference. Artifacts (CSV records, the chunk-size
heatmap, AAC entropy curves, the success table, plots) land in `<output_dir>/rollouts/epoch_NNN/<task>/`
and, as images, in the loggers that take them. The best success rate of `checkpoint_strategy` keeps a
checkpoint (`best_success.ckpt`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import lightning as L
import numpy as np

from vla.envs.config import EnvConfig, env_config
from vla.eval.evaluation import StrategyEvaluator, flatten_metrics, merge_shards
from vla.eval.records import write_description
from vla.eval.rollout_config import RolloutConfig, rollout_config
from vla.inference.base import RolloutStrategy
from vla.report.artifacts import write_evaluation_artifacts
from vla.utils.config import positive_int


class RolloutEvalCallback(L.Callback):
    """`rollout` (a RolloutConfig, or its fields as keywords: configs/callbacks/rollout_eval.yaml composes
    configs/rollout/default.yaml into its node) every `every_n_epochs`; the rest says when and what to keep."""

    WHERE = "callbacks.rollout_eval"

    def __init__(
        self,
        env: EnvConfig | Mapping,
        strategies: Mapping[str, RolloutStrategy],
        every_n_epochs: int = 1,
        checkpoint_strategy: str | None = None,
        on_last_epoch: bool = True,
        artifacts: bool = True,
        output_dir: str | None = None,
        rollout: RolloutConfig | None = None,
        **fields,
    ) -> None:
        super().__init__()
        if rollout is not None and fields:
            raise ValueError(f"{self.WHERE}: a RolloutConfig or its fields {sorted(fields)}, not both")
        self.rollout = rollout_config(fields, self.WHERE) if rollout is None else rollout
        base = env_config(env, f"{self.WHERE}.env")
        self.env_cfgs = self.rollout.env_configs(base, f"{self.WHERE}.")
        if not strategies:
            raise ValueError(f"{self.WHERE}.strategies is empty: select at least one strategy=...")
        for what, name in (
            ("reference", self.rollout.reference),
            ("checkpoint_strategy", checkpoint_strategy),
        ):
            if name is not None and name not in strategies:
                raise ValueError(
                    f"{self.WHERE}.{what}={name!r} is not among the strategies {list(strategies)}"
                )
        positive_int(every_n_epochs, f"{self.WHERE}.every_n_epochs")
        self.strategies = dict(strategies)
        self.every_n_epochs = every_n_epochs
        self.reference = self.rollout.reference or next(iter(self.strategies))
        self.checkpoint_strategy = checkpoint_strategy or self.reference
        self.on_last_epoch, self.artifacts, self.output_dir = on_last_epoch, artifacts, output_dir
        self.evaluator = StrategyEvaluator(self.env_cfgs, self.strategies, self.rollout)
        self.best_success = -1.0
        self.history: list[dict] = []  # per evaluation: epoch, per-task summaries and comparisons

    @property
    def num_episodes(self) -> int:
        return self.rollout.num_episodes

    @property
    def env_cfg(self) -> EnvConfig:
        return self.env_cfgs[0]

    def _due(self, trainer: L.Trainer) -> bool:
        epoch = trainer.current_epoch + 1
        last = trainer.max_epochs is not None and epoch >= trainer.max_epochs
        return epoch % self.every_n_epochs == 0 or (self.on_last_epoch and last) or bool(trainer.fast_dev_run)

    @property
    def descriptions(self) -> dict[str, dict]:
        return {name: s.describe() for name, s in self.strategies.items()}

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or not self._due(trainer):
            return
        policy = pl_module.eval_policy
        epoch_dir = (
            Path(self.output_dir or trainer.default_root_dir)
            / "rollouts"
            / f"epoch_{trainer.current_epoch:03d}"
        )
        videos = {"video_dir": epoch_dir / "videos"}
        if trainer.world_size > 1:  # DDP: each rank runs its shard of the episodes, then all gather
            import torch.distributed as dist

            shard = self.evaluator.run(
                policy, progress=False, shard=(trainer.global_rank, trainer.world_size), **videos
            )
            shards: list = [None] * trainer.world_size
            dist.all_gather_object(shards, shard)
            evaluation = merge_shards(shards, self.reference)
        else:
            evaluation = self.evaluator.run(policy, **videos)
        for task, ev in evaluation.items():
            for name, value in flatten_metrics(ev).items():
                pl_module.log(name, value, sync_dist=False)
            if self.artifacts and trainer.is_global_zero:
                paths = write_evaluation_artifacts(epoch_dir / task, ev, policy.horizon, self.descriptions)
                log_images(trainer, {k: v for k, v in paths.items() if v.suffix == ".png"}, task)
                log_videos(trainer, sorted((epoch_dir / "videos" / task).glob("*.mp4")), task)
        if self.artifacts and trainer.is_global_zero:
            write_description(epoch_dir, policy.horizon, self.descriptions, self.reference)
        self.history.append({"epoch": trainer.current_epoch, "tasks": evaluation})
        self._maybe_checkpoint(trainer, evaluation)

    def _maybe_checkpoint(self, trainer: L.Trainer, evaluation: dict) -> None:
        if self.checkpoint_strategy is None or trainer.fast_dev_run:
            return
        rate = float(
            np.mean([ev.summary[self.checkpoint_strategy]["success_rate"] for ev in evaluation.values()])
        )
        if rate > self.best_success:
            self.best_success = rate
            path = Path(self.output_dir or trainer.default_root_dir) / "checkpoints" / "best_success.ckpt"
            trainer.save_checkpoint(path)

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self.evaluator.close()


def log_images(trainer: L.Trainer, images: dict[str, Path], task: str) -> None:
    """Figures to the loggers that show images (TensorBoard, wandb); CSV loggers are skipped."""
    if not images:
        return
    import imageio.v3 as iio

    for logger in trainer.loggers:
        name = type(logger).__name__
        if name == "TensorBoardLogger":
            for key, path in images.items():
                logger.experiment.add_image(
                    f"rollouts/{task}/{key}",
                    iio.imread(path)[..., :3],
                    trainer.global_step,
                    dataformats="HWC",
                )
        elif name == "WandbLogger":
            logger.log_image(
                key=f"rollouts/{task}",
                images=[str(p) for p in images.values()],
                caption=list(images),
                step=trainer.global_step,
            )


def log_videos(trainer: L.Trainer, videos: list[Path], task: str) -> None:
    """Rollout videos to wandb (TensorBoard's video support needs moviepy; the mp4 files stay on disk)."""
    for logger in trainer.loggers:
        if type(logger).__name__ == "WandbLogger" and videos:
            logger.log_video(
                key=f"rollouts/{task}/videos",
                videos=[str(v) for v in videos],
                caption=[v.stem for v in videos],
                step=trainer.global_step,
            )
