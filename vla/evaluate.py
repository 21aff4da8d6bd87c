"""The job behind scripts/evaluate.py: a saved checkpoint, or a policy served elsewhere (`remote=ws://...`,
vla.deploy.remote), any strategies, tasks and episode counts."""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
import warnings
from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from vla.deploy.remote import RemoteSampler, check_url
from vla.envs.config import env_config, identity
from vla.eval.evaluation import StrategyEvaluator, flatten_metrics
from vla.eval.records import DESCRIPTION, write_description
from vla.eval.rollout_config import RolloutConfig, pick
from vla.inference.sampler import SamplerInfo
from vla.persist.checkpoint import policy_fingerprint
from vla.persist.load import load_any
from vla.report.artifacts import write_evaluation_artifacts
from vla.report.tables import success_table_markdown
from vla.utils.build import build  # also registers the config resolvers
from vla.utils.io import OutputExistsError, atomic_path, check_output_target, claim_output_dir, inside
from vla.utils.pylogger import get_logger

log = get_logger(__name__)

KIND = "evaluation"  # the output marker's kind of an evaluate.py folder


def rollout_of(cfg: DictConfig) -> RolloutConfig:
    """The RolloutConfig whose fields evaluate.yaml holds (configs/rollout/default.yaml composed at its top
    level); `horizon` as the cap and `horizons` are refused with their new names."""
    return pick(cfg, "evaluate")


def evaluation_key(cfg: DictConfig, remote: dict | None = None) -> str:
    """Same checkpoint (path and contents), strategies, env and the rollout's outcome fields (tasks,
    episodes, seeds, caps, perturbation: `RolloutConfig.outcome`) -> same key: safe to resume, also from
    records carried to a fresh clone whose checkpoint was retrained to the same weights. A remote policy is
    named by `remote` instead: its address and the policy its server announces. The env node counts without
    its `kind` (`vla.envs.config.identity`), the caps under the names they had before RolloutConfig: keys
    made before kinds and before RolloutConfig still hold."""
    if remote is not None:
        policy: list = ["remote", json.loads(json.dumps(remote, sort_keys=True, default=str))]
    else:
        ckpt = Path(cfg.ckpt_path)
        policy = [str(ckpt.resolve()), policy_fingerprint(ckpt)]
    desc = {
        "ckpt": policy,
        "strategies": OmegaConf.to_container(cfg.strategies, resolve=True),
        "env": identity(OmegaConf.to_container(cfg.env, resolve=True)),
        **rollout_of(cfg).outcome(),
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:12]


def is_legacy_evaluation(path: Path) -> bool:
    """An evaluate.py folder written before output markers existed: its evaluation.json, or a partial/
    that holds nothing but evaluation keys' folders."""
    if (path / DESCRIPTION).is_file():
        return True
    partial = path / "partial"
    if not partial.is_dir() or partial.is_symlink():
        return False
    runs = list(partial.iterdir())
    return bool(runs) and all(re.fullmatch("[0-9a-f]{12}", p.name) and p.is_dir() for p in runs)


def hydra_files(out_dir: Path) -> set[str]:
    """What Hydra wrote into `out_dir` just before the job started (its .hydra/ and the job's log), when
    `out_dir` is Hydra's run directory: not contents that make the folder someone else's."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return set()
    hydra = HydraConfig.get()
    # A config composed outside a Hydra run (tests, notebooks) leaves the run directory unset (`???`).
    run_dir = OmegaConf.select(hydra, "runtime.output_dir", default=None, throw_on_missing=False)
    if run_dir is None or Path(run_dir).resolve() != out_dir.resolve():
        return set()
    return {name for name in (hydra.output_subdir, f"{hydra.job.name}.log") if name}


def claim_evaluation_dir(cfg: DictConfig, key: str) -> tuple[Path, Path]:
    """Claim `output_dir` before anything is written into it; returns it and the metrics file's path.

    A folder of someone else's files is refused (`check_output_target`). A previous evaluation is joined
    (one `name` resumes there; a benchmark block's per-task evaluations share it), except that replacing
    its results (the metrics file, a task's folder) of a different run needs `overwrite=true`. Every name
    the config gives must stay inside the folder."""
    out_dir = Path(cfg.output_dir)
    metrics = inside(out_dir, cfg.get("metrics_file", "metrics.json"), "metrics_file")
    tasks = list(cfg.get("tasks") or [cfg.env.task])
    for task in tasks:
        inside(out_dir, str(task), "tasks")
    inside(out_dir, f"partial/{key}", "output_dir")  # where the partials go: no link out either
    ignore = hydra_files(out_dir)
    check_output_target(out_dir, KIND, True, is_legacy_evaluation, ignore)
    results = (metrics, *(out_dir / str(t) for t in tasks))
    taken = [str(p.relative_to(out_dir)) for p in results if p.exists() or p.is_symlink()]
    resuming = (out_dir / "partial" / key).is_dir()
    if taken and not resuming and not cfg.get("overwrite", False):
        raise OutputExistsError(
            f"{out_dir} holds the results ({', '.join(taken)}) of another evaluation run: pass "
            "overwrite=true to replace them, or choose another output_dir (or name)"
        )
    return claim_output_dir(out_dir, KIND, True, is_legacy_evaluation, ignore), metrics


def check_policy_source(cfg: DictConfig) -> None:
    """Exactly one of ckpt_path (an existing file or folder) and remote (a websocket address)."""
    if cfg.get("remote") and cfg.get("ckpt_path"):
        raise ValueError(
            f"ckpt_path={cfg.ckpt_path} and remote={cfg.remote}: evaluate one policy, give only one of them"
        )
    if cfg.get("remote"):
        check_url(cfg.remote)
        return
    if not cfg.get("ckpt_path"):
        raise ValueError(
            "ckpt_path is required: python scripts/evaluate.py ckpt_path=path/to/last.ckpt "
            "(or remote=ws://host:port for a policy served elsewhere)"
        )
    if not Path(cfg.ckpt_path).exists():
        raise FileNotFoundError(f"ckpt_path={cfg.ckpt_path} does not exist")


def connect_remote(cfg: DictConfig) -> RemoteSampler:
    """The served policy of `remote=`; its API key is read from the environment variable that
    `remote_api_key_env` names, so it never lands in a config, a log or the process list."""
    variable = cfg.get("remote_api_key_env")
    api_key = os.environ.get(variable) if variable else None
    return RemoteSampler(cfg.remote, api_key=api_key, timeout_s=float(cfg.get("remote_timeout_s", 30.0)))


def warn_deterministic(policy, strategies: dict) -> list[str]:
    """The strategies that read the spread of N samples, named in a warning when the policy's samples
    are all equal (a deterministic policy: ACT at inference); returns them."""
    if not SamplerInfo.of(policy).deterministic:
        return []
    spread = [name for name, s in strategies.items() if getattr(s, "num_samples", 1) > 1]
    if spread:
        warnings.warn(
            f"the policy is deterministic (its N samples of an observation are equal): {spread} read the "
            "samples' spread (AAC's entropy, BID's consensus) and have nothing to read; their results are "
            "those of a fixed rule",
            stacklevel=2,
        )
    return spread


def evaluate(cfg: DictConfig) -> dict[str, float]:
    check_policy_source(cfg)
    rollout = rollout_of(cfg)  # every rollout field checked before anything slow starts
    env_cfgs = rollout.env_configs(env_config(cfg.env, "env"))
    start = time.time()
    remote = connect_remote(cfg) if cfg.get("remote") else None
    try:
        return _evaluate(cfg, rollout, env_cfgs, remote, start)
    finally:
        if remote is not None:
            remote.close()


def _evaluate(
    cfg: DictConfig, rollout: RolloutConfig, env_cfgs: list, remote: RemoteSampler | None, start: float
) -> dict[str, float]:
    key = evaluation_key(cfg, None if remote is None else remote.identity())
    out_dir, metrics_path = claim_evaluation_dir(cfg, key)
    if remote is not None:
        policy = remote
        cfg = cfg.copy()  # no checkpoint folder, so no weak policy beside it: BID runs without one
        with open_dict(cfg):
            cfg.weak_checkpoint = None
    else:
        policy = load_any(cfg.ckpt_path).to(cfg.get("device", "cpu"))  # a .ckpt or a pretrained directory
    strategies = {name: build(node, f"strategies.{name}") for name, node in cfg.strategies.items()}
    warn_deterministic(policy, strategies)
    evaluator = StrategyEvaluator(env_cfgs, strategies, rollout)
    resume_dir = out_dir / "partial" / key
    if resume_dir.exists():
        log.info(f"resuming the evaluation saved in {resume_dir}")
    try:
        evaluation = evaluator.run(
            policy, resume_dir=resume_dir, video_dir=out_dir / "videos", block_log=True, run_key=key
        )
    finally:
        evaluator.close()
    metrics: dict[str, float] = {}
    describe = {name: s.describe() for name, s in strategies.items()}
    for task, ev in evaluation.items():
        metrics.update(flatten_metrics(ev, prefix="eval"))
        write_evaluation_artifacts(out_dir / task, ev, policy.horizon, describe)
        print(
            success_table_markdown(
                ev.summary,
                evaluator.reference,
                ev.comparisons,
                title=f"{task}: {rollout.num_episodes} paired episodes per strategy",
            )
        )
    write_description(out_dir, policy.horizon, describe, evaluator.reference)
    with atomic_path(metrics_path) as tmp:
        tmp.write_text(json.dumps(metrics, indent=1))
    if remote is not None:
        log.info(f"remote {remote.url}: {json.dumps(remote.traffic.summary())}")
    print(f"evaluated in {time.time() - start:.0f} s; artifacts in {out_dir}")
    return metrics
