"""Run seeded episodes of a policy under a strategy, robomimic-style: horizon cap, stop on success,
success OR-ed over time. Every strategy gets the same episode seeds, so comparisons are paired."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from vla.envs import EnvConfig, get_task
from vla.envs.initial_states import episode_seeds  # noqa: F401 (re-exported)
from vla.envs.vector import make_envs
from vla.inference.base import RolloutStrategy
from vla.inference.sampler import ChunkSampler
from vla.types import EpisodeResult, ReplanRecord
from vla.utils.seeding import policy_noise_seed


class RolloutRunner:
    """A batch of envs (made once, reused by every strategy), stepped together; episodes are dealt to envs
    as they free up, so the result of an episode depends only on its seed."""

    def __init__(
        self,
        env_cfg: EnvConfig,
        num_envs: int = 1,
        subprocess: bool = False,
        timeout_s: float = 120.0,
        torch_threads: int | None = 1,
        perturbation=None,
        env_retries: int = 2,
    ) -> None:
        """`env_retries`: how often an episode whose env worker died is re-run, from the same seed and
        policy noise, on a fresh worker before it is recorded as an error."""
        self.env_cfg, self.torch_threads, self.env_retries = env_cfg, torch_threads, env_retries
        self.reruns = 0  # episodes re-run after an env worker died
        self.instruction = get_task(env_cfg.task).instruction
        self.envs = make_envs(env_cfg, num_envs, subprocess=subprocess, timeout_s=timeout_s)
        if perturbation is not None:
            for i in range(self.envs.num_envs):
                self.envs.call(i, "set_perturbation", perturbation)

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
        frames: dict[int, list[np.ndarray]] = {}
        num_envs = self.envs.num_envs
        threads = torch.get_num_threads()
        if self.torch_threads:  # small-batch inference next to busy env processes: extra threads only wait
            torch.set_num_threads(self.torch_threads)
        restore = evaluation_mode(policy)
        strategy.start(num_envs)
        pending = list(enumerate(seeds))
        obs: list[dict | None] = [None] * num_envs
        current: list[tuple[int, int] | None] = [None] * num_envs
        steps = [0] * num_envs
        results: list[EpisodeResult] = []
        bar = tqdm(
            total=len(seeds),
            desc=f"rollouts {self.env_cfg.task}/{strategy.name}",
            disable=not progress,
            leave=False,
        )

        attempts: dict[int, int] = {}  # episode -> re-runs after a dead env worker

        def launch(env_idx: int, job: tuple[int, int]) -> None:
            episode, seed = job
            obs[env_idx], current[env_idx], steps[env_idx] = (
                self.envs.reset(env_idx, seed),
                (episode, seed),
                0,
            )
            strategy.reset_env(env_idx, episode, policy_noise_seed(seed, noise_seed))
            if episode < video_episodes:
                frames[env_idx] = [self.envs.call(env_idx, "render_frame")]

        def finish(env_idx: int, info: dict) -> None:
            episode, seed = current[env_idx]
            if env_idx in frames:
                write_video(Path(video_dir) / f"{strategy.name}_ep{episode:03d}.mp4", frames.pop(env_idx))
            replans = [r for r in strategy.records if r.env == env_idx and r.episode == episode]
            results.append(
                EpisodeResult(
                    self.env_cfg.task,
                    strategy.name,
                    episode,
                    seed,
                    bool(info.get("success")),
                    steps[env_idx],
                    len(replans),
                    sum(r.num_samples for r in replans),
                    info.get("error"),
                    json.dumps(info.get("perturbations") or []),
                )
            )
            bar.update(1)
            current[env_idx] = None
            if pending:
                launch(env_idx, pending.pop(0))

        def rerun(env_idx: int, info: dict) -> None:
            """The worker died (and was replaced): the episode starts over from its seed, its records gone."""
            episode, seed = current[env_idx]
            attempts[episode] = attempts.get(episode, 0) + 1
            self.reruns += 1
            strategy.discard_episode(env_idx, episode)
            frames.pop(env_idx, None)
            tqdm.write(
                f"{self.env_cfg.task}/{strategy.name}: episode {episode} (seed {seed}) lost its env worker "
                f"({info['error'].splitlines()[0]}); re-running it ({attempts[episode]}/{self.env_retries})"
            )
            launch(env_idx, (episode, seed))

        for i in range(min(num_envs, len(pending))):
            launch(i, pending.pop(0))
        try:
            with torch.inference_mode():
                while any(c is not None for c in current):
                    active = [i for i, c in enumerate(current) if c is not None]
                    batch = {k: np.stack([obs[i][k] for i in active]) for k in obs[active[0]]}
                    batch["instruction"] = [self.instruction] * len(active)
                    actions = strategy.act(policy, batch, active, [steps[i] for i in active])
                    for env_idx, (ob, _, done, info) in zip(
                        active, self.envs.step(active, actions), strict=True
                    ):
                        steps[env_idx] += 1
                        obs[env_idx] = ob
                        if env_idx in frames and ob:
                            frames[env_idx].append(self.envs.call(env_idx, "render_frame"))
                        if (
                            done
                            and info.get("error")
                            and attempts.get(current[env_idx][0], 0) < self.env_retries
                        ):
                            rerun(env_idx, info)
                        elif done:
                            finish(env_idx, info)
        finally:
            bar.close()
            restore()
            torch.set_num_threads(threads)
        results.sort(key=lambda r: r.episode)
        return results, list(strategy.records)

    def close(self) -> None:
        self.envs.close()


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
