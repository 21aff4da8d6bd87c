"""Stateful rollout strategies: per-env action queues on top of `policy.sample_chunks`.

Each env in a vector keeps its own queue and replans when it runs out, so envs may replan at
different steps and a finished env resets alone. Noise is seeded per (episode, replan), so results
do not depend on which envs happen to replan together.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import torch

from vla.policy import ChunkSamples, FlowPolicy
from vla.utils.seeding import derive_seed


@dataclass
class ReplanRecord:
    """One row per replan, as the strategy contract lists (the chunk-size heatmap reads these)."""

    env: int
    episode: int
    inference: int
    step: int
    chunk_size: int
    num_samples: int
    ms: float
    extra: dict = field(default_factory=dict)


class RolloutStrategy(ABC):
    """Owns per-env queues; subclasses choose what to enqueue from the sampled chunks."""

    name: str = "strategy"
    num_samples: int = 1

    def __init__(self) -> None:
        self.queues: list[deque] = []
        self.episode: list[int] = []
        self.episode_seed: list[int] = []
        self.inference: list[int] = []
        self.records: list[ReplanRecord] = []

    def start(self, num_envs: int) -> None:
        self.queues = [deque() for _ in range(num_envs)]
        self.episode, self.episode_seed, self.inference = [-1] * num_envs, [0] * num_envs, [0] * num_envs
        self.records = []

    def reset_env(self, env: int, episode: int, episode_seed: int) -> None:
        self.queues[env].clear()
        self.episode[env], self.episode_seed[env], self.inference[env] = episode, episode_seed, 0

    def act(
        self, policy: FlowPolicy, obs: dict[str, np.ndarray], active: list[int], steps: list[int]
    ) -> np.ndarray:
        """Actions [len(active), D] for the active envs; `obs` holds their stacked observations."""
        empty = [j for j, env in enumerate(active) if not self.queues[env]]
        if empty:
            sub_obs = {k: v[empty] for k, v in obs.items()}
            envs = [active[j] for j in empty]
            seeds = [derive_seed(self.episode_seed[e], "replan", self.inference[e]) for e in envs]
            start = time.perf_counter()
            samples = policy.sample_chunks(sub_obs, self.num_samples, seeds=seeds)
            chunks, sizes, extras = self.choose(samples, envs)
            ms = (time.perf_counter() - start) * 1000 / len(envs)
            for row, env in enumerate(envs):
                self.queues[env].extend(chunks[row, : sizes[row]])
                self.records.append(
                    ReplanRecord(
                        env,
                        self.episode[env],
                        self.inference[env],
                        steps[empty[row]],
                        int(sizes[row]),
                        self.num_samples,
                        ms,
                        extras[row],
                    )
                )
                self.inference[env] += 1
        return np.stack([self.queues[env].popleft() for env in active])

    @abstractmethod
    def choose(self, samples: ChunkSamples, envs: list[int]) -> tuple[np.ndarray, list[int], list[dict]]:
        """From samples [B, N, H, D], the raw chunk to queue per row, its length, and extra record fields."""


class FixedChunk(RolloutStrategy):
    """Execute the first h actions of one sampled chunk, then replan (h = H is GR00T's default)."""

    def __init__(self, h: int = 16, name: str | None = None) -> None:
        super().__init__()
        if h < 1:
            raise ValueError(f"fixed strategy needs h >= 1, got {h}")
        self.h = h
        self.name = name or f"fixed_h{h}"

    def choose(self, samples: ChunkSamples, envs: list[int]) -> tuple[np.ndarray, list[int], list[dict]]:
        horizon = samples.raw.shape[2]
        if self.h > horizon:
            raise ValueError(f"{self.name}: h={self.h} exceeds the policy horizon {horizon}")
        raw = samples.raw[:, 0].to(torch.float64).cpu().numpy()
        return raw, [self.h] * len(envs), [{} for _ in envs]
