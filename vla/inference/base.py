"""The rollout-strategy machinery: per-env bookkeeping, action queues on top of `policy.sample_chunks`,
where the policy is any chunk sampler (vla.inference.sampler.ChunkSampler: ours, or one served elsewhere).

Each env in a vector keeps its own queue and replans when it runs out, so AAC can choose a
different h* per env and a finished env resets alone. Noise is seeded per (episode, replan), so a
result does not depend on which envs happen to replan together.

Simulated inference delay d (the contract's semantics): the chunk sampled from the observation at
step t is available at step t + d, so its first d actions are dropped; meanwhile the previous queue
keeps executing (its last action is held if it runs dry). A strategy therefore replans when d
actions are left. The first chunk of an episode is waited for (the robot starts once it is ready).
"""

from __future__ import annotations

import importlib
import inspect
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import torch
from torch import Tensor

from vla.inference.sampler import ChunkSampler, ChunkSamples
from vla.types import ReplanRecord
from vla.utils.limits import MAX_SAMPLES, check_count
from vla.utils.seeding import derive_seed


@dataclass
class Choice:
    """What a strategy decided for one env: the chosen chunk (raw and normalized [H, D]) and its length."""

    raw: np.ndarray
    normalized: np.ndarray
    size: int
    extra: dict = field(default_factory=dict)


DESCRIBED = ("h", "num_samples", "alpha", "tau", "execute")  # what reports need to know of a strategy


class RolloutStrategy(ABC):
    """Per-env episode bookkeeping and replan records; `act` returns the actions of the active envs."""

    name: str = "strategy"
    kind: ClassVar[str]  # what it is, for reports: fixed, ensemble, ema, bid, aac, rtc

    def describe(self) -> dict:
        """{"kind", and those of h, num_samples, alpha, execute it has}: written beside the records."""
        return {"kind": self.kind, **{k: getattr(self, k) for k in DESCRIBED if hasattr(self, k)}}

    def __init__(self, num_samples: int = 1, delay: int = 0) -> None:
        check_count(type(self).__name__, "num_samples", num_samples, MAX_SAMPLES)
        if delay < 0:
            raise ValueError(f"delay must be >= 0 control steps, got {delay}")
        self.num_samples, self.delay = num_samples, delay
        self.records: list[ReplanRecord] = []

    # episode bookkeeping -------------------------------------------------------------------------
    def start(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self.episode, self.episode_seed, self.inference = [-1] * num_envs, [0] * num_envs, [0] * num_envs
        self.records = []

    def discard_episode(self, env: int, episode: int) -> None:
        """Forget an episode's replans (its env died and it is re-run from the start)."""
        self.records = [r for r in self.records if not (r.env == env and r.episode == episode)]

    def reset_env(self, env: int, episode: int, episode_seed: int) -> None:
        self.episode[env], self.episode_seed[env], self.inference[env] = episode, episode_seed, 0

    def replan_seeds(self, envs: list[int]) -> list[int]:
        """Noise seeds per (episode, replan): a result does not depend on which envs replan together."""
        return [derive_seed(self.episode_seed[e], "replan", self.inference[e]) for e in envs]

    @abstractmethod
    def act(
        self, policy: ChunkSampler, obs: dict[str, np.ndarray], active: list[int], steps: list[int]
    ) -> np.ndarray:
        """Actions [len(active), D] for the active envs; `obs` holds their stacked observations."""


class ChunkQueueStrategy(RolloutStrategy):
    """Owns per-env queues and the previous chunk; subclasses choose what to execute from the samples."""

    def start(self, num_envs: int) -> None:
        super().start(num_envs)
        self.queues = [deque() for _ in range(num_envs)]
        self.last: list[Choice | None] = [None] * num_envs
        self.last_step = [0] * num_envs
        self.held = [None] * num_envs

    def reset_env(self, env: int, episode: int, episode_seed: int) -> None:
        super().reset_env(env, episode, episode_seed)
        self.queues[env].clear()
        self.last[env], self.held[env] = None, None

    def prior(self, env: int, step: int, normalized: bool = False) -> np.ndarray | None:
        """The previous chunk's not-yet-reached steps, aligned so that index 0 is `step`."""
        last = self.last[env]
        if last is None:
            return None
        tail = (last.normalized if normalized else last.raw)[step - self.last_step[env] :]
        return tail if len(tail) else None

    # the step ----------------------------------------------------------------------------------
    def act(
        self, policy: ChunkSampler, obs: dict[str, np.ndarray], active: list[int], steps: list[int]
    ) -> np.ndarray:
        due = [j for j, env in enumerate(active) if self._due(env)]
        if due:
            self._replan(policy, take_rows(obs, due), [active[j] for j in due], [steps[j] for j in due])
        return np.stack([self._pop(env) for env in active])

    def _due(self, env: int) -> bool:
        return self.last[env] is None or len(self.queues[env]) <= self.delay

    def _pop(self, env: int) -> np.ndarray:
        if self.queues[env]:
            self.held[env] = self.queues[env].popleft()
        return self.held[env]

    def _replan(self, policy: ChunkSampler, obs: dict, envs: list[int], steps: list[int]) -> None:
        seeds = self.replan_seeds(envs)
        start = time.perf_counter()
        choices = self.choose(policy, obs, envs, steps, seeds)
        ms = (time.perf_counter() - start) * 1000 / len(envs)
        for env, step, choice in zip(envs, steps, choices, strict=True):
            first = self.last[env] is None
            skip = 0 if first else self.delay  # those steps pass while the chunk is computed
            queue = self.queues[env]
            while len(queue) < skip:  # the old queue ran dry: hold its last action
                queue.append(queue[-1] if queue else self.held[env])
            size = max(choice.size, skip + 1)
            queue.extend(choice.raw[skip:size])
            self.last[env], self.last_step[env] = choice, step
            self.records.append(
                ReplanRecord(
                    env,
                    self.episode[env],
                    self.inference[env],
                    step,
                    size,
                    self.samples_per_replan,
                    ms,
                    choice.extra,
                )
            )
            self.inference[env] += 1

    @property
    def samples_per_replan(self) -> int:
        return self.num_samples

    @abstractmethod
    def choose(
        self, policy: ChunkSampler, obs: dict, envs: list[int], steps: list[int], seeds: list[int]
    ) -> list[Choice]:
        """One Choice per env in `envs`."""


def take_rows(obs: dict, rows: list[int]) -> dict:
    """The given rows of a batched obs dict (arrays and lists, such as instructions)."""
    return {
        k: v[rows] if isinstance(v, np.ndarray | Tensor) else [v[r] for r in rows] for k, v in obs.items()
    }


def to_numpy(x: Tensor) -> np.ndarray:
    return x.detach().to(torch.float64).cpu().numpy()


def make_choices(samples: ChunkSamples, index: Tensor | list[int], sizes, extras=None) -> list[Choice]:
    rows = range(samples.raw.shape[0])
    idx = [int(i) for i in index]
    raw, norm = to_numpy(samples.raw), to_numpy(samples.normalized)
    return [
        Choice(raw[b, idx[b]], norm[b, idx[b]], int(sizes[b]), (extras or [{}] * len(idx))[b]) for b in rows
    ]


def check_h(name: str, h: int, horizon: int) -> None:
    if not 1 <= h <= horizon:
        raise ValueError(f"{name}: h={h} must lie in [1, policy horizon {horizon}]")


def group_by_prior(strategy: ChunkQueueStrategy, envs: list[int], steps: list[int]) -> list[list[int]]:
    """Row groups sharing a prior length (0 = no prior): kernels take one prior shape per call."""
    groups: dict[int, list[int]] = {}
    for row, (env, step) in enumerate(zip(envs, steps, strict=True)):
        prior = strategy.prior(env, step)
        groups.setdefault(0 if prior is None else len(prior), []).append(row)
    return list(groups.values())


def describe_strategy_config(node: dict) -> dict:
    """`RolloutStrategy.describe()` of a strategy config ({_target_, params}), without building it (its
    interpolations, e.g. BID's weak checkpoint, need not resolve): the class's defaults, then the config's."""
    module, _, name = node["_target_"].rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    defaults = {
        k: p.default
        for k, p in inspect.signature(cls.__init__).parameters.items()
        if p.default is not p.empty
    }
    values = {**defaults, **{k: v for k, v in node.items() if k != "_target_"}}
    return {"kind": cls.kind, **{k: values[k] for k in DESCRIBED if k in values}}
