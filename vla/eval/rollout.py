"""Run seeded episodes of a policy under a strategy, robomimic-style: horizon cap, stop on success,
success OR-ed over time. Every strategy gets the same episode seeds, so comparisons are paired."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from vla.envs import EnvConfig
from vla.envs.features import check_reads
from vla.envs.initial_states import episode_seeds  # noqa: F401 (re-exported)
from vla.envs.libero_tasks import shifted_instruction
from vla.envs.perturb import PerturbationConfig
from vla.envs.vector import make_envs
from vla.eval.rollout_config import RolloutConfig, rollout_config
from vla.inference.base import RolloutStrategy
from vla.inference.sampler import ChunkSampler
from vla.types import EpisodeResult, ReplanRecord
from vla.utils.config import build_dataclass
from vla.utils.seeding import policy_noise_seed


class RolloutRunner:
    """A batch of envs (made once, reused by every strategy), stepped together; episodes are dealt to envs
    as they free up, so the result of an episode depends only on its seed."""

    def __init__(
        self, env_cfg: EnvConfig, num_envs: int = 1, rollout: RolloutConfig | None = None, **fields
    ) -> None:
        """`num_envs` envs of `env_cfg`, run as `rollout` says (or a RolloutConfig of `fields`: subprocess,
        timeout_s, torch_threads, perturbation, env_retries, the re-runs, from the same seed and policy
        noise on a fresh worker, of an episode whose env worker died before it is recorded as an error)."""
        if rollout is not None and fields:
            raise ValueError(f"RolloutRunner takes a RolloutConfig or its fields {sorted(fields)}, not both")
        rollout = rollout_config(fields, "RolloutRunner") if rollout is None else rollout
        self.env_cfg, self.torch_threads, self.env_retries = (
            env_cfg,
            rollout.torch_threads,
            rollout.env_retries,
        )
        self.reruns = 0  # episodes re-run after an env worker died
        perturbation = rollout.perturbation and build_dataclass(
            PerturbationConfig, rollout.perturbation, "perturbation"
        )
        shift = perturbation.instruction_shift if perturbation else 0  # the words only: not the env's
        wrong = shifted_instruction(env_cfg.task, shift) if shift else None
        self.envs = make_envs(env_cfg, num_envs, subprocess=rollout.subprocess, timeout_s=rollout.timeout_s)
        self.instruction = wrong or self.envs.instruction  # as the env states it, in this process or a worker
        if perturbation and perturbation.physical:
            for i in range(self.envs.num_envs):
                self.envs.call(i, "set_perturbation", rollout.perturbation)

    def run(
        self,
        policy: ChunkSampler,
        strategy: RolloutStrategy,
        seeds: Sequence[int],
        progress: bool = False,
        video_episodes: int = 0,
        video_dir: str | Path | None = None,
        noise_seed: int = 0,
    ) -> tuple[list[EpisodeResult], list[ReplanRecord]]:
        """Episodes for `seeds`; the first `video_episodes` are filmed from the env's `video_camera`
        into `video_dir/<strategy>_ep<k>.mp4`. `noise_seed` changes the policy's sampling noise only
        (initial states and perturbations stay those of the episode seed): repeats of one evaluation
        with different noise seeds separate the policy's randomness from the strategy's effect."""
        if video_episodes and not self.env_cfg.video_camera:
            raise ValueError("video_episodes > 0 needs env.video_camera (e.g. agentview)")
        threads = torch.get_num_threads()
        if self.torch_threads:  # small-batch inference next to busy env processes: extra threads only wait
            torch.set_num_threads(self.torch_threads)
        restore = evaluation_mode(policy)
        strategy.start(self.envs.num_envs)
        film = Filming(video_episodes, video_dir)
        episodes = Rollout(self, policy, strategy, seeds, film, noise_seed, progress)
        try:
            episodes.deal()
            with torch.inference_mode():
                while episodes.active():
                    episodes.step()
        finally:
            episodes.bar.close()
            restore()
            torch.set_num_threads(threads)
        return sorted(episodes.results, key=lambda r: r.episode), list(strategy.records)

    def close(self) -> None:
        self.envs.close()


@dataclass
class Filming:
    """Which episodes are filmed (the first `episodes`) and where their videos go."""

    episodes: int = 0
    video_dir: str | Path | None = None

    def first_frames(self, envs, env: int, episode: int) -> list[np.ndarray] | None:
        """The reset frame of a filmed episode; None for one that is not filmed."""
        return [envs.call(env, "render_frame")] if episode < self.episodes else None

    def write(self, strategy: str, episode: int, frames: list[np.ndarray]) -> None:
        write_video(Path(self.video_dir) / f"{strategy}_ep{episode:03d}.mp4", frames)


@dataclass
class Slot:
    """One env's episode in flight: which episode and seed it runs, its latest observation, the steps it
    has taken, how often it was re-run after its env worker died, and its frames when it is filmed."""

    episode: int
    seed: int
    obs: dict[str, np.ndarray]
    steps: int = 0
    attempts: int = 0
    frames: list[np.ndarray] | None = None


class Rollout:
    """One strategy's episodes over a runner's envs: seeds are dealt to the envs' slots in order as they
    free up, every active slot steps together, and a finished slot becomes an EpisodeResult."""

    def __init__(
        self,
        runner: RolloutRunner,
        policy: ChunkSampler,
        strategy: RolloutStrategy,
        seeds: Sequence[int],
        film: Filming,
        noise_seed: int,
        progress: bool,
    ) -> None:
        self.runner, self.envs, self.policy, self.strategy = runner, runner.envs, policy, strategy
        self.film, self.noise_seed, self.task = film, noise_seed, runner.env_cfg.task
        self.pending, self.checked = list(enumerate(seeds)), False
        self.slots: list[Slot | None] = [None] * self.envs.num_envs
        self.results: list[EpisodeResult] = []
        self.bar = tqdm(
            total=len(seeds), desc=f"rollouts {self.task}/{strategy.name}", disable=not progress, leave=False
        )

    def deal(self) -> None:
        """The first seeds, one to each env (fewer seeds than envs leave the rest idle)."""
        for env in range(min(len(self.slots), len(self.pending))):
            self.launch(env, *self.pending.pop(0))

    def active(self) -> list[int]:
        return [env for env, slot in enumerate(self.slots) if slot is not None]

    def launch(self, env: int, episode: int, seed: int, attempts: int = 0) -> None:
        """Reset `env` to the episode's seed and the strategy to its policy noise."""
        obs = self.envs.reset(env, seed)
        self.strategy.reset_env(env, episode, policy_noise_seed(seed, self.noise_seed))
        frames = self.film.first_frames(self.envs, env, episode)
        self.slots[env] = Slot(episode, seed, obs, attempts=attempts, frames=frames)

    def step(self) -> None:
        """One action for every active env, then each env's step taken and its end, if it came, handled."""
        active = self.active()
        steps = [self.slots[env].steps for env in active]
        actions = self.strategy.act(self.policy, self.batch(active), active, steps)
        for env, (obs, _, done, info) in zip(active, self.envs.step(active, actions), strict=True):
            self.advance(env, obs)
            if done:
                self.end(env, info)

    def batch(self, active: list[int]) -> dict:
        """The active slots' observations stacked under the env kind's canonical feature names (what a
        policy reads, vla.envs.features), with the task's instruction for each."""
        obs = [self.slots[env].obs for env in active]
        batch: dict = self.runner.env_cfg.observe({k: np.stack([o[k] for o in obs]) for k in obs[0]})
        if not self.checked:  # a policy that reads what this kind does not give fails before its first step
            check_reads(getattr(self.policy, "state_dims", None) or {}, batch, self.runner.env_cfg.kind)
            self.checked = True
        batch["instruction"] = [self.runner.instruction] * len(active)
        return batch

    def advance(self, env: int, obs: dict[str, np.ndarray]) -> None:
        slot = self.slots[env]
        slot.steps, slot.obs = slot.steps + 1, obs
        if slot.frames is not None and obs:  # a dead worker's step has no observation to film
            slot.frames.append(self.envs.call(env, "render_frame"))

    def end(self, env: int, info: dict) -> None:
        """A dead worker's episode is re-run while retries are left; any other end is a result."""
        if info.get("error") and self.slots[env].attempts < self.runner.env_retries:
            self.rerun(env, info)
        else:
            self.finish(env, info)

    def finish(self, env: int, info: dict) -> None:
        """The slot's EpisodeResult (and video); the env takes the next pending seed."""
        slot = self.slots[env]
        if slot.frames is not None:
            self.film.write(self.strategy.name, slot.episode, slot.frames)
        self.results.append(self.result(env, slot, info))
        self.bar.update(1)
        self.slots[env] = None
        if self.pending:
            self.launch(env, *self.pending.pop(0))

    def result(self, env: int, slot: Slot, info: dict) -> EpisodeResult:
        replans = [r for r in self.strategy.records if r.env == env and r.episode == slot.episode]
        return EpisodeResult(
            self.task,
            self.strategy.name,
            slot.episode,
            slot.seed,
            bool(info.get("success")),
            slot.steps,
            len(replans),
            sum(r.num_samples for r in replans),
            info.get("error"),
            json.dumps(info.get("perturbations") or []),
        )

    def rerun(self, env: int, info: dict) -> None:
        """The worker died (and was replaced): the episode starts over from its seed, its records gone."""
        slot = self.slots[env]
        attempts = slot.attempts + 1
        self.runner.reruns += 1
        self.strategy.discard_episode(env, slot.episode)
        tqdm.write(
            f"{self.task}/{self.strategy.name}: episode {slot.episode} (seed {slot.seed}) lost its env worker "
            f"({info['error'].splitlines()[0]}); re-running it ({attempts}/{self.runner.env_retries})"
        )
        self.launch(env, slot.episode, slot.seed, attempts)


def evaluation_mode(policy: ChunkSampler):
    """Put a torch policy in eval mode; returns what restores its mode. A sampler without train/eval
    (one served elsewhere, vla.deploy.remote) is left as it is."""
    if not all(hasattr(policy, name) for name in ("training", "eval", "train")):
        return lambda: None
    was_training = policy.training
    policy.eval()
    return lambda: policy.train(was_training)


def write_video(path: Path, frames: Sequence[np.ndarray], fps: int = 20) -> Path:
    """An mp4 (H.264 through imageio's ffmpeg), written to a temporary name and renamed."""
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # ffmpeg picks the container from the suffix
    try:
        iio.imwrite(tmp, np.stack(frames), fps=fps, codec="libx264", macro_block_size=1)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
