"""Where a rollout's time goes: env resets, env steps, the policy's replans and the rest, per episode.

An evaluation block is `RolloutRunner.run` over one task's seeds. `time_block` runs one with a single env
in this process (one job per core, no worker IPC) and times every `reset`, `step` and `sample_chunks` it
makes, so that the seconds of one core an episode costs split into what the simulator needs and what we
add. `scripts/bench_rollouts.py` prints it, with and without `vla.envs.sim_reuse`.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field


@dataclass
class Stopwatch:
    seconds: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def timed(self, name: str, fn: Callable) -> Callable:
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start
                self.calls[name] += 1

        return wrapper


class TimedEnv:
    """An env whose resets and steps are timed; everything else passes through."""

    def __init__(self, env, watch: Stopwatch) -> None:
        self._env = env
        self.reset = watch.timed("reset", env.reset)
        self.step = watch.timed("step", env.step)

    def __getattr__(self, name: str):
        return getattr(self._env, name)


class TimedPolicy:
    def __init__(self, policy, watch: Stopwatch) -> None:
        self._policy = policy
        self.sample_chunks = watch.timed("replan", policy.sample_chunks)

    def __getattr__(self, name: str):
        return getattr(self._policy, name)


@dataclass
class BlockPace:
    episodes: int
    steps: int  # env steps the episodes took (the rollout's, without LIBERO's wait steps)
    successes: int
    outcomes: list[tuple[bool, int]]  # (success, length) per episode, in seed order
    build_s: float
    wall_s: float
    seconds: dict[str, float]
    calls: dict[str, int]

    @property
    def per_episode(self) -> dict[str, float]:
        """Seconds of the block per episode: reset, step, replan, and the rest (the runner, strategies)."""
        parts = {k: self.seconds.get(k, 0.0) / self.episodes for k in ("reset", "step", "replan")}
        parts["other"] = self.wall_s / self.episodes - sum(parts.values())
        return parts

    @property
    def episodes_per_core_hour(self) -> float:
        return 3600.0 * self.episodes / self.wall_s


def time_block(env_cfg, policy, strategy, seeds: Sequence[int], torch_threads: int = 1) -> BlockPace:
    """One block of episodes from `seeds`, one env in this process, every call timed."""
    from vla.eval.rollout import RolloutRunner

    watch = Stopwatch()
    start = time.perf_counter()
    runner = RolloutRunner(env_cfg, num_envs=1, torch_threads=torch_threads)
    build = time.perf_counter() - start
    try:
        runner.envs.envs[0] = TimedEnv(runner.envs.envs[0], watch)
        start = time.perf_counter()
        results, _ = runner.run(TimedPolicy(policy, watch), strategy, list(seeds))
        wall = time.perf_counter() - start
    finally:
        runner.close()
    return BlockPace(
        episodes=len(results),
        steps=sum(r.length for r in results),
        successes=sum(r.success for r in results),
        outcomes=[(r.success, r.length) for r in results],
        build_s=build,
        wall_s=wall,
        seconds=dict(watch.seconds),
        calls=dict(watch.calls),
    )
