"""Rollouts in robosuite during validation: every n epochs, n seeded episodes per strategy.

Every strategy runs on the same initial states (paired), envs are built lazily on first use and
shared by all strategies, the sanity check is skipped, and results land in the loggers under
`val/<task>/<strategy>/...` and as a Markdown table in the run directory.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path

import lightning as L

from vla.envs import EnvConfig
from vla.eval.report import format_success_table, summarize
from vla.eval.rollout import EpisodeResult, RolloutRunner, episode_seeds
from vla.inference.strategies import RolloutStrategy
from vla.utils.config import build_dataclass
from vla.utils.io import atomic_path


class RolloutEvalCallback(L.Callback):
    def __init__(
        self,
        env: EnvConfig | Mapping,
        strategies: Mapping[str, RolloutStrategy],
        num_episodes: int = 10,
        every_n_epochs: int = 1,
        num_envs: int = 1,
        subprocess: bool = False,
        torch_threads: int | None = 1,
        horizon: int | None = None,
        seed: int = 0,
        on_last_epoch: bool = True,
        progress: bool = True,
        output_dir: str | None = None,
    ) -> None:
        super().__init__()
        self.env_cfg = build_dataclass(EnvConfig, env, "callbacks.rollout_eval.env")
        if horizon is not None:  # a rollout cap of its own, without touching the env used for demos
            self.env_cfg = dataclasses.replace(self.env_cfg, horizon=horizon)
        if not strategies:
            raise ValueError("callbacks.rollout_eval.strategies is empty: select at least one strategy=...")
        for name, strategy in strategies.items():
            if not isinstance(strategy, RolloutStrategy):
                raise ValueError(
                    f"strategies.{name} is {type(strategy).__name__}, expected a RolloutStrategy"
                )
            strategy.name = name
        if num_episodes < 1 or every_n_epochs < 1 or num_envs < 1:
            raise ValueError("rollout_eval needs num_episodes, every_n_epochs and num_envs >= 1")
        self.strategies = dict(strategies)
        self.num_episodes, self.every_n_epochs, self.num_envs = num_episodes, every_n_epochs, num_envs
        self.seed, self.on_last_epoch, self.progress = seed, on_last_epoch, progress
        self.output_dir = output_dir
        self.subprocess, self.torch_threads = subprocess, torch_threads
        self._runner: RolloutRunner | None = None
        self.history: list[dict] = []  # one entry per evaluation: epoch, per-strategy summaries
        self.last_results: list[EpisodeResult] = []

    def _due(self, trainer: L.Trainer) -> bool:
        epoch = trainer.current_epoch + 1
        last = trainer.max_epochs is not None and epoch >= trainer.max_epochs
        return epoch % self.every_n_epochs == 0 or (self.on_last_epoch and last) or bool(trainer.fast_dev_run)

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or not self._due(trainer):
            return
        if self._runner is None:
            self._runner = RolloutRunner(
                self.env_cfg, self.num_envs, subprocess=self.subprocess, torch_threads=self.torch_threads
            )
        seeds = episode_seeds(self.env_cfg.task, self.num_episodes, self.seed)
        results: list[EpisodeResult] = []
        for strategy in self.strategies.values():
            episodes, _ = self._runner.run(pl_module.eval_policy, strategy, seeds, progress=self.progress)
            results += episodes
        summary = summarize(results)
        task = self.env_cfg.task
        for name, row in summary.items():
            for metric in (
                "success_rate",
                "success_low",
                "success_high",
                "mean_length",
                "samples_per_episode",
            ):
                pl_module.log(f"val/{task}/{name}/{metric}", float(row[metric]), sync_dist=False)
        self.last_results = results
        self.history.append({"epoch": trainer.current_epoch, "summary": summary})
        self._write_table(trainer, summary)

    def _write_table(self, trainer: L.Trainer, summary: dict) -> None:
        out = Path(self.output_dir or trainer.default_root_dir) / "rollouts"
        table = format_success_table(summary, title=f"{self.env_cfg.task}, epoch {trainer.current_epoch}")
        with atomic_path(out / f"epoch_{trainer.current_epoch:03d}.md") as tmp:
            tmp.write_text(table + "\n")

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if self._runner is not None:
            self._runner.close()
            self._runner = None
