"""Collect scripted demonstrations: parallel, resumable, atomic, successes only.

Each attempted episode i becomes a shard (`<out>.parts/ep_00042.hdf5`, or `ep_00042.failed`), so an
interrupted collection resumes where it stopped and a larger `num_demos` extends an existing one.
The final robomimic-format file is merged from the shards and renamed into place.

Every shard records the version of the code that made it (the expert's and the env's source,
`collection_version`) and a hash of the collection config; a resumed collection refuses shards of
another version or config, naming them, unless `mix_versions=true`. The merged file records its
fingerprint (its episodes' content, the config and the commit: `vla.data.hdf5.read_provenance`).
"""

from __future__ import annotations

import itertools
import json
import multiprocessing as mp
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from vla.data.experts import EXPERTS, ExpertNoise, make_expert
from vla.data.hdf5 import (
    DatasetError,
    Episode,
    check_dataset_target,
    open_hdf5,
    read_episode_file,
    read_provenance,
    write_dataset,
    write_episode_file,
)
from vla.envs.base import Env
from vla.envs.config import EnvConfig, env_config, recorded
from vla.envs.make import make_env
from vla.envs.robosuite_env import env_args
from vla.utils.cli import ReportedInterrupt
from vla.utils.config import build_dataclass
from vla.utils.fingerprint import code_version, digest_json, module_closure, source_version
from vla.utils.io import atomic_path
from vla.utils.pylogger import get_logger
from vla.utils.seeding import derive_seed

log = get_logger(__name__)


@dataclass
class CollectConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    num_demos: int = 50
    out_path: str = "data/demos/Lift.hdf5"
    workers: int = 1
    seed: int = 0
    noise: ExpertNoise = field(default_factory=ExpertNoise)
    max_attempts_factor: float = 2.0  # give up after this many attempts per wanted demo
    overwrite: bool = False  # replace an out_path dataset that no collection with these settings wrote
    mix_versions: bool = False  # resume from shards of another code version or config (each one named)

    def __post_init__(self) -> None:
        self.env = env_config(self.env, "collect.env")
        self.noise = build_dataclass(ExpertNoise, self.noise, "collect.noise")
        if self.num_demos < 1:
            raise ValueError(f"CollectConfig.num_demos must be >= 1, got {self.num_demos}")
        if self.workers < 1:
            raise ValueError(f"CollectConfig.workers must be >= 1, got {self.workers}")

    def manifest(self) -> dict:
        """What must match for existing shards to be reused (the path wobble only when it is on, and the
        env's cap under its old name, `horizon`, so shards collected before either still match)."""
        noise = asdict(self.noise)
        if not noise["path_std"]:
            for key in ("path_std", "path_tau", "contact_distance"):
                noise.pop(key)
        return {"env": recorded(asdict(self.env)), "seed": self.seed, "noise": noise}


@dataclass
class CollectResult:
    path: Path
    num_demos: int
    num_failed: int
    mean_length: float
    fingerprint: str | None = None  # the dataset's (vla.data.hdf5.read_provenance)


VERSION_KEY, CONFIG_KEY = "vla_expert_version", "vla_collect_config"  # what each shard records


def expert_version(task: str) -> str:
    """The source of `task`'s scripted expert: the modules of its class and bases, and what they use
    within vla.data.experts (`vla.utils.fingerprint.source_version`)."""
    if task not in EXPERTS:
        raise ValueError(f"no scripted expert for task {task!r}; available: {sorted(EXPERTS)}")
    classes = [c for c in EXPERTS[task].__mro__ if c.__module__ not in ("builtins", "abc")]
    return source_version([*module_closure(classes, "vla.data.experts"), *classes])


def env_version(env: EnvConfig) -> str:
    """The env's code: its class's modules within vla.envs, its kind's config and task facts (the modules
    of their classes, not all they import: the config module makes every kind), and the installed versions
    of the kind's simulators."""
    classes = [c for c in env.env_class().__mro__ if c.__module__.startswith("vla.")]
    facts = [type(env), type(env.facts)]
    return source_version([*module_closure(classes, "vla.envs"), *classes, *facts], env.simulators)


def collection_version(env: EnvConfig) -> str:
    """What a shard's episode depends on beyond its config: the expert's and the env's code."""
    return digest_json({"expert": expert_version(env.task), "env": env_version(env)})


def shard_identity(cfg: CollectConfig) -> dict[str, str]:
    """What every shard of this collection records: the code version and a hash of the config."""
    return {VERSION_KEY: collection_version(cfg.env), CONFIG_KEY: digest_json(cfg.manifest())}


_WORKER: dict = {}


def _init_worker(cfg: CollectConfig, identity: dict[str, str]) -> None:
    _WORKER["cfg"] = cfg
    _WORKER["identity"] = identity
    _WORKER["env"] = make_env(cfg.env)


def _init_pool_worker(cfg: CollectConfig, identity: dict[str, str]) -> None:
    """Ctrl-C is the parent's to handle: a worker finishes its episode instead of printing a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(cfg, identity)


def run_expert_episode(
    env: Env,
    task: str,
    seed: int,
    noise: ExpertNoise | None = None,
    expert_seed: int | None = None,
    max_steps: int | None = None,
) -> tuple[bool, Episode]:
    """One expert episode from `env.reset(seed)` (the expert's draws from `expert_seed`, default `seed`),
    until success or the cap; obs_t is recorded before action_t, as robomimic does."""
    obs = env.reset(seed)
    expert = make_expert(task, np.random.default_rng(seed if expert_seed is None else expert_seed), noise)
    expert.reset(env.env, obs)
    frames: dict[str, list] = {k: [] for k in obs}
    actions, rewards, dones, states = [], [], [], []
    done, info = False, {"success": False}
    while not done:
        states.append(env.get_state())
        for k, v in obs.items():
            frames[k].append(v)
        action = expert.act(env.env, obs)
        obs, reward, done, info = env.step(action)
        actions.append(action)
        rewards.append(reward)
        dones.append(done)
        done = done or (max_steps is not None and len(actions) >= max_steps)
    episode = Episode(
        obs={k: np.stack(v) for k, v in frames.items()},
        actions=np.stack(actions),
        rewards=np.asarray(rewards),
        dones=np.asarray(dones),
        states=np.stack(states),
        attrs={"seed": seed, "instruction": env.instruction},
    )
    return bool(info["success"]), episode


def _attempt(index: int) -> tuple[int, bool, int]:
    cfg: CollectConfig = _WORKER["cfg"]
    parts = _parts_dir(cfg)
    seed = derive_seed("demo", cfg.env.task, cfg.seed, index)
    success, episode = run_expert_episode(_WORKER["env"], cfg.env.task, seed, cfg.noise)
    if success:
        episode.attrs.update(_WORKER["identity"])
        write_episode_file(parts / f"ep_{index:05d}.hdf5", episode)
    else:
        with atomic_path(parts / f"ep_{index:05d}.failed") as tmp:
            tmp.write_text(json.dumps({"length": len(episode), **_WORKER["identity"]}))
    return index, success, len(episode)


def _parts_dir(cfg: CollectConfig) -> Path:
    return Path(f"{cfg.out_path}.parts")


def _check_manifest(cfg: CollectConfig) -> None:
    parts = _parts_dir(cfg)
    parts.mkdir(parents=True, exist_ok=True)
    manifest_path = parts / "manifest.json"
    wanted = json.loads(json.dumps(cfg.manifest()))
    if manifest_path.exists():
        found = json.loads(manifest_path.read_text())
        if found != wanted:
            diff = sorted(k for k in set(found) | set(wanted) if found.get(k) != wanted.get(k))
            if not cfg.mix_versions:
                raise ValueError(
                    f"{parts} holds demos collected with other settings (differs in {diff}); "
                    f"delete it, choose another out_path, or pass mix_versions=true to add to them"
                )
            log.warning(f"mix_versions=true: {parts} was started with other settings (differs in {diff})")
    else:
        with atomic_path(manifest_path) as tmp:
            tmp.write_text(json.dumps(wanted, indent=1))


def _shard_is_whole(path: Path) -> bool:
    """A shard that opens and holds as many actions as it says (a truncated or garbled one does not)."""
    try:
        with open_hdf5(path) as f:
            group = f.get("episode")
            return (
                group is not None
                and "actions" in group
                and group.attrs.get("num_samples") == len(group["actions"])
            )
    except DatasetError:
        return False


def _finished_attempts(parts: Path) -> dict[int, bool]:
    """Attempt index -> success, from the shards on disk; unreadable shards are removed and re-collected."""
    done = {}
    for p in sorted(parts.glob("ep_*.*")):
        if p.suffix not in (".hdf5", ".failed"):
            continue
        if p.suffix == ".hdf5" and not _shard_is_whole(p):
            log.warning(f"{p} is damaged (it does not open whole): collecting that episode again")
            p.unlink()
            continue
        done[int(p.stem.split("_")[1])] = p.suffix == ".hdf5"
    return done


def _recorded_identity(path: Path) -> dict:
    """The version and config a shard records ({} where it records none: written before shards did)."""
    if path.suffix == ".failed":
        try:
            record = json.loads(path.read_text())
        except ValueError:  # a bare length: an attempt of an older collection
            return {}
        return {k: record[k] for k in (VERSION_KEY, CONFIG_KEY) if isinstance(record, dict) and k in record}
    with open_hdf5(path) as f:
        attrs = f["episode"].attrs
        return {k: str(attrs[k]) for k in (VERSION_KEY, CONFIG_KEY) if k in attrs}


def foreign_shards(parts: Path, done: dict[int, bool], identity: dict[str, str]) -> dict[str, list[str]]:
    """The shards made by another code version or config than `identity`: {what differs: shard names}."""
    labels = {VERSION_KEY: "expert/env code version", CONFIG_KEY: "collection config"}
    found: dict[str, list[str]] = {}
    for index in sorted(done):
        path = parts / f"ep_{index:05d}.{'hdf5' if done[index] else 'failed'}"
        recorded = _recorded_identity(path)
        for key, label in labels.items():
            if recorded.get(key) != identity[key]:
                value = recorded.get(key)
                what = f"{label} {value[:12]}" if value else f"{label} not recorded"
                found.setdefault(what, []).append(path.name)
    return found


def _names(names: list[str], limit: int = 8) -> str:
    more = f" and {len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


def _check_shards(cfg: CollectConfig, parts: Path, done: dict[int, bool], identity: dict[str, str]) -> None:
    """Refuse to resume from shards of another code version or config, naming them, unless asked to mix."""
    foreign = foreign_shards(parts, done, identity)
    if not foreign:
        return
    listed = "; ".join(f"{what}: {_names(names)}" for what, names in foreign.items())
    ours = f"this run's: code {identity[VERSION_KEY][:12]}, config {identity[CONFIG_KEY][:12]}"
    if not cfg.mix_versions:
        raise ValueError(
            f"{parts} holds shards made by other code or settings than this collection ({ours}): {listed}. "
            "Delete those shards to collect them again with this code, or pass mix_versions=true to keep "
            "them (the dataset then records every version it mixes)"
        )
    log.warning(f"mix_versions=true: keeping {parts}'s shards of other versions ({ours}): {listed}")


def _made_by(cfg: CollectConfig, episodes: list[Episode]) -> dict:
    """The dataset's provenance: the collection config with every code version and config hash its demos
    were made with (several only under mix_versions), and the commit of this checkout."""
    versions = sorted({str(e.attrs.get(VERSION_KEY, "not recorded")) for e in episodes})
    configs = sorted({str(e.attrs.get(CONFIG_KEY, "not recorded")) for e in episodes})
    config = {**cfg.manifest(), "num_demos": cfg.num_demos, "expert_versions": versions, "configs": configs}
    return {"config": json.loads(json.dumps(config, default=str)), "code": code_version()}


def collect_demos(cfg: CollectConfig, progress: bool = True) -> CollectResult:
    # out_path is this collection's own when its shards' manifest is there (a resumed or grown collection
    # rewrites it); any other file there is replaced only with overwrite=true, and never a non-dataset
    ours = (_parts_dir(cfg) / "manifest.json").exists()
    check_dataset_target(cfg.out_path, overwrite=ours or cfg.overwrite)
    _check_manifest(cfg)
    parts = _parts_dir(cfg)
    done = _finished_attempts(parts)
    identity = shard_identity(cfg)
    _check_shards(cfg, parts, done, identity)
    max_attempts = int(np.ceil(cfg.num_demos * cfg.max_attempts_factor))
    successes = sum(done.values())
    bar = tqdm(
        total=cfg.num_demos,
        initial=min(successes, cfg.num_demos),
        desc=f"demos {cfg.env.task}",
        disable=not progress,
        unit="demo",
    )
    pending = (i for i in range(max_attempts) if i not in done)
    ctx = mp.get_context("spawn")  # never fork after GL init
    pool = None
    if cfg.workers > 1:
        pool = ProcessPoolExecutor(
            cfg.workers, mp_context=ctx, initializer=_init_pool_worker, initargs=(cfg, identity)
        )
    else:
        _init_worker(cfg, identity)
    try:
        while successes < cfg.num_demos:
            wave_size = min(max(cfg.num_demos - successes, cfg.workers), 4 * cfg.workers)
            wave = list(itertools.islice(pending, wave_size))
            if not wave:
                break
            for index, success, _ in pool.map(_attempt, wave) if pool else map(_attempt, wave):
                done[index] = success
                if success and successes < cfg.num_demos:
                    bar.update(1)
                successes += success
    except KeyboardInterrupt:
        bar.close()
        if pool:  # the running episodes finish and are kept; the queued ones are dropped
            pool.shutdown(cancel_futures=True)
        kept_now = sum(_finished_attempts(parts).values())
        print(
            f"\ninterrupted: {kept_now} {cfg.env.task} demo(s) are kept in {parts}; "
            f"run the same command again to resume",
            file=sys.stderr,
        )
        raise ReportedInterrupt from None
    finally:
        bar.close()
        if pool:
            pool.shutdown()
        _WORKER.clear()
    kept = sorted(i for i, ok in done.items() if ok)[: cfg.num_demos]
    failed = sum(1 for i, ok in done.items() if not ok and i <= (kept[-1] if kept else -1))
    if len(kept) < cfg.num_demos:
        raise RuntimeError(
            f"only {len(kept)} of {cfg.num_demos} {cfg.env.task} demos succeeded in {max_attempts} attempts; "
            f"the expert is unreliable under these settings"
        )
    episodes = [read_episode_file(parts / f"ep_{i:05d}.hdf5") for i in kept]
    args = json.loads(json.dumps(env_args(cfg.env), default=str))
    args["vla"] = {"collect": cfg.manifest()}
    made_by = _made_by(cfg, episodes)
    write_dataset(cfg.out_path, episodes, args, overwrite=True, provenance=made_by)  # ours, or asked for
    fingerprint = read_provenance(cfg.out_path)["fingerprint"]
    mean = float(np.mean([len(e) for e in episodes]))
    return CollectResult(Path(cfg.out_path), len(kept), failed, mean, fingerprint)
