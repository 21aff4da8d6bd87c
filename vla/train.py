"""The training job behind scripts/train.py: build everything from the composed config, fit, report."""

from __future__ import annotations

import time
from pathlib import Path

import lightning as L
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

import vla.utils.resolvers  # noqa: F401  (registers ${dirname:...})

REQUIRED_KEYS = ("data", "model", "trainer", "env", "paths", "seed")


def build(node: DictConfig, where: str, **kwargs):
    """`hydra.utils.instantiate` with an error that names the config key that failed."""
    try:
        return instantiate(node, _convert_="all", **kwargs)
    except InstantiationException as err:
        cause = err.__cause__ or err
        raise ValueError(f"config '{where}' could not be built: {cause}") from err


def validate(cfg: DictConfig) -> None:
    missing = [k for k in REQUIRED_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"config lacks required key(s) {missing}")
    if cfg.data.get("horizon") != cfg.model.policy.get("horizon"):
        raise ValueError(
            f"data.horizon={cfg.data.get('horizon')} differs from model.policy.horizon={cfg.model.policy.get('horizon')}"
        )


def resolve_ckpt_path(ckpt_path: str | None, cfg: DictConfig) -> str | None:
    """`last`: the newest `last.ckpt` of this task's earlier runs, so `ckpt_path=last` resumes."""
    if ckpt_path != "last":
        if ckpt_path and not Path(ckpt_path).exists():
            raise FileNotFoundError(f"ckpt_path={ckpt_path} does not exist")
        return ckpt_path
    runs = Path(cfg.paths.log_dir) / cfg.get("task_name", "train")
    found = sorted(runs.glob("**/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise FileNotFoundError(f"ckpt_path=last: no last.ckpt under {runs}")
    print(f"resuming from {found[-1]}")
    return str(found[-1])


def train(cfg: DictConfig) -> dict[str, float]:
    validate(cfg)
    start = time.time()
    L.seed_everything(cfg.seed, workers=True)
    datamodule = build(cfg.data, "data")
    model = build(cfg.model, "model")
    callbacks = [
        build(node, f"callbacks.{name}")
        for name, node in (cfg.get("callbacks") or {}).items()
        if node is not None
    ]
    loggers = [
        build(node, f"logger.{name}") for name, node in (cfg.get("logger") or {}).items() if node is not None
    ]
    trainer: L.Trainer = build(cfg.trainer, "trainer", callbacks=callbacks, logger=loggers or False)
    for logger in trainer.loggers:  # empty under fast_dev_run: no wandb run for a smoke test
        logger.log_hyperparams(OmegaConf.to_container(cfg, resolve=True))
    trainer.fit(model, datamodule=datamodule, ckpt_path=resolve_ckpt_path(cfg.get("ckpt_path"), cfg))
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    _print_summary(cfg, trainer, callbacks, time.time() - start)
    return metrics


def _print_summary(cfg: DictConfig, trainer: L.Trainer, callbacks: list, seconds: float) -> None:
    from callbacks.rollout_eval import RolloutEvalCallback
    from vla.eval.artifacts import success_table_markdown

    print(
        f"\n== {cfg.get('task_name', 'train')} finished in {seconds:.0f} s; outputs in {Path(cfg.paths.output_dir)}"
    )
    ckpt = getattr(trainer.checkpoint_callback, "last_model_path", "") or ""
    if ckpt and Path(ckpt).exists():
        print(f"checkpoint: {ckpt}")
    for cb in callbacks:
        if isinstance(cb, RolloutEvalCallback) and cb.history:
            last = cb.history[-1]
            for task, ev in last["tasks"].items():
                title = f"{task} rollouts after epoch {last['epoch'] + 1} ({cb.num_episodes} paired episodes each)"
                print(success_table_markdown(ev["summary"], cb.reference, ev["comparisons"], title=title))
            where = (
                Path(cb.output_dir or trainer.default_root_dir) / "rollouts" / f"epoch_{last['epoch']:03d}"
            )
            print(
                f"rollout artifacts (records CSV, chunk-size heatmaps, entropy curves, plots, videos): {where}"
            )
    runs = sorted((Path(cfg.paths.output_dir) / "wandb").glob("offline-run-*"))
    if runs:
        print(f"offline wandb run: {runs[-1]}  (upload with: wandb sync {runs[-1]})")
