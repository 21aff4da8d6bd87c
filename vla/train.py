"""The training job behind scripts/train.py: build everything from the composed config, fit, report."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import lightning as L
from omegaconf import DictConfig, OmegaConf

from vla.envs.config import identity
from vla.envs.features import recorded_config
from vla.persist.checkpoint import read_checkpoint
from vla.utils.build import build
from vla.utils.io import atomic_path
from vla.utils.pylogger import get_logger

log = get_logger(__name__)

REQUIRED_KEYS = ("data", "model", "trainer", "env", "paths", "seed")


def validate(cfg: DictConfig) -> None:
    missing = [k for k in REQUIRED_KEYS if k not in cfg]
    if missing:
        raise ValueError(f"config lacks required key(s) {missing}")
    if cfg.data.get("horizon") != cfg.model.policy.get("horizon"):
        raise ValueError(
            f"data.horizon={cfg.data.get('horizon')} differs from model.policy.horizon={cfg.model.policy.get('horizon')}"
        )


RUN_IDENTITY_KEYS = ("seed", "env", "data", "model")  # what fixes a run's weights: a resume must match them


def resolve_ckpt_path(ckpt_path: str | None, cfg: DictConfig) -> str | None:
    """`last`: the newest `last.ckpt` of this task's earlier runs whose config matches this one (seed, env,
    data, model), so `ckpt_path=last` never resumes another experiment. The checkpoint is read once as
    data (`vla.persist.checkpoint.read_checkpoint`): a file that holds code is refused before Lightning
    sees it."""
    if ckpt_path is None:
        return None
    if ckpt_path == "last":
        ckpt_path = _matching_last_checkpoint(cfg)
        log.info(f"resuming from {ckpt_path}")
    elif not Path(ckpt_path).exists():
        raise FileNotFoundError(f"ckpt_path={ckpt_path} does not exist")
    read_checkpoint(ckpt_path)
    return str(ckpt_path)


def _run_identity(node: DictConfig) -> dict:
    """The run's seed, env, data and model; the env without its `kind`, which its task implies, and the
    features under their raw keys, so that a run saved before env kinds or their features existed matches
    the same config now."""
    found = {
        k: OmegaConf.to_container(node[k], resolve=False)
        if isinstance(node.get(k), DictConfig)
        else node.get(k)
        for k in RUN_IDENTITY_KEYS
    }
    if isinstance(found["env"], dict):
        found["env"] = identity(found["env"])
    return recorded_config(found)  # features under the raw keys runs were saved with before features


def _matching_last_checkpoint(cfg: DictConfig) -> str:
    runs = Path(cfg.paths.log_dir) / cfg.get("task_name", "train")
    found = sorted(runs.glob("**/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime, reverse=True)
    if not found:
        raise FileNotFoundError(f"ckpt_path=last: no last.ckpt under {runs}")
    wanted = _run_identity(cfg)
    for ckpt in found:
        saved = ckpt.parent.parent / ".hydra" / "config.yaml"
        if saved.exists() and _run_identity(OmegaConf.load(saved)) == wanted:
            return str(ckpt)
    newest = found[0].parent.parent / ".hydra" / "config.yaml"
    if not newest.exists():
        raise ValueError(
            f"ckpt_path=last: {found[0]} has no saved config ({newest}) to check against this run's; "
            f"pass its path as ckpt_path=... to resume it anyway"
        )
    other = _run_identity(OmegaConf.load(newest))
    differs = [k for k in RUN_IDENTITY_KEYS if other[k] != wanted[k]]
    raise ValueError(
        f"ckpt_path=last: none of the {len(found)} last.ckpt under {runs} was trained with this config; the "
        f"newest, {found[0]}, differs in {differs} (its config: {newest}). Resume it by path (ckpt_path=...) "
        f"with its settings, or start afresh"
    )


def carry_weak_checkpoint(ckpt_path: str | None, cfg: DictConfig) -> Path | None:
    """A resumed run is a new run directory: bring BID's weak policy (saved early in the original run, next
    to its checkpoints) along, or BID would silently lose its forward contrast."""
    target = cfg.get("weak_checkpoint")
    if not ckpt_path or not target or Path(target).exists():
        return None
    source = Path(ckpt_path).parent / Path(target).name
    if not source.exists() or source.resolve() == Path(target).resolve():
        return None
    with atomic_path(target) as tmp:
        shutil.copy2(source, tmp)
    log.info(f"carried BID's weak policy {source} -> {target}")
    return Path(target)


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
    ckpt_path = resolve_ckpt_path(cfg.get("ckpt_path"), cfg)
    carry_weak_checkpoint(ckpt_path, cfg)
    trainer.fit(model, datamodule=datamodule, ckpt_path=ckpt_path, weights_only=True)
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    _print_summary(cfg, trainer, callbacks, time.time() - start)
    return metrics


def _print_summary(cfg: DictConfig, trainer: L.Trainer, callbacks: list, seconds: float) -> None:
    from vla.callbacks.rollout_eval import RolloutEvalCallback
    from vla.report.tables import success_table_markdown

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
                print(success_table_markdown(ev.summary, cb.reference, ev.comparisons, title=title))
            where = (
                Path(cb.output_dir or trainer.default_root_dir) / "rollouts" / f"epoch_{last['epoch']:03d}"
            )
            print(
                f"rollout artifacts (records CSV, chunk-size heatmaps, entropy curves, plots, videos): {where}"
            )
    runs = sorted((Path(cfg.paths.output_dir) / "wandb").glob("offline-run-*"))
    if runs:
        print(f"offline wandb run: {runs[-1]}  (upload with: wandb sync {runs[-1]})")
