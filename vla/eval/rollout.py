"""Run seeded episodes of a policy under a strategy, robomimic-style: horizon cap, stop on success,
success OR-ed over time. Every strategy gets the same episode seeds, so comparisons are paired."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from vla.envs import EnvConfig, RobosuiteEnv
from vla.inference.strategies import ReplanRecord, RolloutStrategy
from vla.policy import FlowPolicy
from vla.utils.seeding import derive_seed


@dataclass
class EpisodeResult:
    task: str
    strategy: str
    episode: int
    seed: int
    success: bool
    length: int
    num_replans: int
    num_samples: int


def episode_seeds(task: str, num_episodes: int, seed: int = 0) -> list[int]:
    """The initial-state seeds of an evaluation: a function of (task, index, seed) only."""
    return [derive_seed("eval", task, seed, i) for i in range(num_episodes)]


class RolloutRunner:
    """Holds a few envs in this process (made once, reused by every strategy) and steps them as a batch."""

    def __init__(self, env_cfg: EnvConfig, num_envs: int = 1) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.env_cfg = env_cfg
        self.envs = [RobosuiteEnv(env_cfg) for _ in range(num_envs)]

    def run(
        self, policy: FlowPolicy, strategy: RolloutStrategy, seeds: Sequence[int], progress: bool = False
    ) -> tuple[list[EpisodeResult], list[ReplanRecord]]:
        was_training = policy.training
        policy.eval()
        strategy.start(len(self.envs))
        pending = list(enumerate(seeds))
        obs: list[dict | None] = [None] * len(self.envs)
        current: list[tuple[int, int] | None] = [None] * len(self.envs)
        results: list[EpisodeResult] = []
        bar = tqdm(
            total=len(seeds),
            desc=f"rollouts {self.env_cfg.task}/{strategy.name}",
            disable=not progress,
            leave=False,
        )

        def launch(env_idx: int) -> None:
            episode, seed = pending.pop(0)
            obs[env_idx] = self.envs[env_idx].reset(seed)
            current[env_idx] = (episode, seed)
            strategy.reset_env(env_idx, episode, seed)

        for i in range(min(len(self.envs), len(pending))):
            launch(i)
        try:
            with torch.inference_mode():
                while any(c is not None for c in current):
                    active = [i for i, c in enumerate(current) if c is not None]
                    batch = {k: np.stack([obs[i][k] for i in active]) for k in obs[active[0]]}
                    actions = strategy.act(policy, batch, active, [self.envs[i].steps for i in active])
                    for j, env_idx in enumerate(active):
                        env = self.envs[env_idx]
                        obs[env_idx], _, done, info = env.step(actions[j])
                        if done:
                            episode, seed = current[env_idx]
                            replans = [
                                r for r in strategy.records if r.env == env_idx and r.episode == episode
                            ]
                            results.append(
                                EpisodeResult(
                                    self.env_cfg.task,
                                    strategy.name,
                                    episode,
                                    seed,
                                    bool(info["success"]),
                                    env.steps,
                                    len(replans),
                                    sum(r.num_samples for r in replans),
                                )
                            )
                            bar.update(1)
                            current[env_idx] = None
                            if pending:
                                launch(env_idx)
        finally:
            bar.close()
            policy.train(was_training)
        results.sort(key=lambda r: r.episode)
        return results, list(strategy.records)

    def close(self) -> None:
        for env in self.envs:
            env.close()
