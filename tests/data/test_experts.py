"""Scripted experts: each succeeds on seeded episodes, and its randomness is seeded and real."""

from __future__ import annotations

import numpy as np
import pytest

from vla.data.collect import run_expert_episode
from vla.envs.robosuite_env import EnvConfig, RobosuiteEnv

TASKS = ["Stack", "PickPlaceCan", "Door", "NutAssemblyRound"]


@pytest.fixture(scope="module", params=TASKS)
def env(request):
    env = RobosuiteEnv(EnvConfig(task=request.param))
    yield env
    env.close()


def rollout(
    env: RobosuiteEnv, env_seed: int, rng_seed: int, max_steps: int | None = None
) -> tuple[bool, np.ndarray]:
    """One expert episode, stopped at success or the cap (default: the task's horizon): (success, actions)."""
    success, episode = run_expert_episode(
        env, env.cfg.task, env_seed, expert_seed=rng_seed, max_steps=max_steps
    )
    return success, episode.actions


def test_expert_succeeds(env: RobosuiteEnv) -> None:
    for i in range(3):
        success, actions = rollout(env, env_seed=i, rng_seed=1000 + i)
        assert success, f"{env.cfg.task}: episode {i} failed after {len(actions)} steps"
        assert np.all(np.abs(actions) <= 1.0)


def test_expert_randomness_is_seeded(env: RobosuiteEnv) -> None:
    first = rollout(env, env_seed=7, rng_seed=1, max_steps=150)[1]
    again = rollout(env, env_seed=7, rng_seed=1, max_steps=150)[1]
    other = rollout(env, env_seed=7, rng_seed=2, max_steps=150)[1]
    np.testing.assert_array_equal(first, again)  # same env seed and expert seed: the same episode
    # another expert seed, same scene: another demonstration. Action noise alone (std 0.05) gives a mean
    # gap of ~0.06; other waypoints, speeds and pauses give 0.12-0.3 (measured).
    steps = min(len(first), len(other))
    assert np.abs(first[:steps, :3] - other[:steps, :3]).mean() > 0.08
