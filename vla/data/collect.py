"""Collect scripted demonstrations: parallel, resumable, atomic, successes only.

Each attempted episode i becomes a shard (`<out>.parts/ep_00042.hdf5`, or `ep_00042.failed`), so an
interrupted collection resumes where it stopped and a larger `num_demos` extends an existing one.
The final robomimic-format file is merged from the shards and renamed into place.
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

from vla.data.experts import ExpertNoise, make_expert
from vla.data.hdf5 import (
    DatasetError,
    Episode,
    check_dataset_target,
    open_hdf5,
    read_episode_file,
    write_dataset,
    write_episode_file,
)
from vla.envs import EnvConfig, RobosuiteEnv
from vla.envs.make import make_env
from vla.envs.robosuite_env import env_args
from vla.utils.cli import ReportedInterrupt
from vla.utils.config import build_dataclass
from vla.utils.io import atomic_path
from vla.utils.seeding import derive_seed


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

    def __post_init__(self) -> None:
        self.env = build_dataclass(EnvConfig, self.env, "collect.env")
        self.noise = build_dataclass(ExpertNoise, self.noise, "collect.noise")
        if self.num_demos < 1:
            raise ValueError(f"CollectConfig.num_demos must be >= 1, got {self.num_demos}")
        if self.workers < 1:
            raise ValueError(f"CollectConfig.workers must be >= 1, got {self.workers}")

    def manifest(self) -> dict:
        """What must match for existing shards to be reused (the path wobble only when it is on, so shards
        collected before it existed still match)."""
        noise = asdict(self.noise)
        if not noise["path_std"]:
            for key in ("path_std", "path_tau", "contact_distance"):
                noise.pop(key)
        return {"env": asdict(self.env), "seed": self.seed, "noise": noise}


@dataclass
class CollectResult:
    path: Path
    num_demos: int
    num_failed: int
    mean_length: float


_WORKER: dict = {}


def _init_worker(cfg: CollectConfig) -> None:
    _WORKER["cfg"] = cfg
    _WORKER["env"] = make_env(cfg.env)


def _init_pool_worker(cfg: CollectConfig) -> None:
    """Ctrl-C is the parent's to handle: a worker finishes its episode instead of printing a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _init_worker(cfg)


def run_expert_episode(
    env: RobosuiteEnv,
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
        write_episode_file(parts / f"ep_{index:05d}.hdf5", episode)
    else:
        (parts / f"ep_{index:05d}.failed").write_text(str(len(episode)))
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
            raise ValueError(
                f"{parts} holds demos collected with other settings (differs in {diff}); "
                f"delete it or choose another out_path"
            )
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
            print(f"{p} is damaged (it does not open whole): collecting that episode again", file=sys.stderr)
            p.unlink()
            continue
        done[int(p.stem.split("_")[1])] = p.suffix == ".hdf5"
    return done


def collect_demos(cfg: CollectConfig, progress: bool = True) -> CollectResult:
    # out_path is this collection's own when its shards' manifest is there (a resumed or grown collection
    # rewrites it); any other file there is replaced only with overwrite=true, and never a non-dataset
    ours = (_parts_dir(cfg) / "manifest.json").exists()
    check_dataset_target(cfg.out_path, overwrite=ours or cfg.overwrite)
    _check_manifest(cfg)
    parts = _parts_dir(cfg)
    done = _finished_attempts(parts)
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
            cfg.workers, mp_context=ctx, initializer=_init_pool_worker, initargs=(cfg,)
        )
    else:
        _init_worker(cfg)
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
    write_dataset(cfg.out_path, episodes, args, overwrite=True)  # checked above: ours, or asked for
    return CollectResult(Path(cfg.out_path), len(kept), failed, float(np.mean([len(e) for e in episodes])))
