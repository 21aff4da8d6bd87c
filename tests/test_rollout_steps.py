"""RolloutRunner.run reads as named steps over one slot per env (issue #40, item 5), and the dealing
those steps do is pinned on a scripted vector env: which env runs which episode, in which order envs
reset, what a re-run after a dead worker keeps, and what an episode that keeps failing records. The
simulator-backed runs of the same contract are tests/test_rollout.py and (slow) tests/test_worker_faults.py."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import torch

import vla.eval.rollout as rollout
from vla.envs import EnvConfig
from vla.inference.strategies import FixedChunk
from vla.policy import ChunkSamples

ROOT = Path(__file__).resolve().parents[1]
MAX_RUN_LINES = 40  # signature, docstring, the setup and the calls to the steps
MAX_FUNCTION_LINES = 60


class ScriptedEnvs:
    """A vector env whose episode with seed s lasts s % 5 + 2 steps and succeeds for even s; env
    `dies` reports a dead worker on its first step, `deaths` times. Logs every reset. Its instruction is
    its own, not the Lift table's that its config names."""

    instruction = "stack the scripted blocks"

    def __init__(self, num_envs: int, dies: int | None = None, deaths: int = 0) -> None:
        self.num_envs, self.dies, self.deaths = num_envs, dies, deaths
        self.seed, self.t, self.resets = [0] * num_envs, [0] * num_envs, []

    def reset(self, index: int, seed: int) -> dict[str, np.ndarray]:
        self.resets.append((index, seed))
        self.seed[index], self.t[index] = seed, 0
        return {"x": np.array([float(seed)])}

    def step(self, indices, actions) -> list[tuple]:
        assert len(indices) == len(actions)
        return [self._step(i) for i in indices]

    def _step(self, i: int) -> tuple:
        self.t[i] += 1
        if i == self.dies and self.deaths and self.t[i] == 1:
            self.deaths -= 1
            return {}, 0.0, True, {"error": "env worker died\ntraceback"}
        done = self.t[i] == self.seed[i] % 5 + 2
        return {"x": np.array([float(self.t[i])])}, 0.0, done, {"success": done and self.seed[i] % 2 == 0}

    def call(self, index: int, method: str, *args):
        raise AssertionError(f"unexpected call {method} on env {index}")

    def close(self) -> None:
        pass


class ZeroPolicy:
    horizon, action_dim, training = 4, 7, False

    def sample_chunks(self, obs, num_samples=1, *, seeds=None, noise=None):
        assert obs["instruction"] == [ScriptedEnvs.instruction] * len(obs["x"])  # the env's, every row
        raw = torch.zeros(len(obs["x"]), num_samples, self.horizon, 7, dtype=torch.float64)
        return ChunkSamples(raw, raw.clone())


def scripted_runner(monkeypatch, envs: ScriptedEnvs, retries: int = 2) -> rollout.RolloutRunner:
    monkeypatch.setattr(rollout, "make_envs", lambda cfg, n, subprocess=False, timeout_s=0: envs)
    return rollout.RolloutRunner(EnvConfig(task="Lift"), num_envs=envs.num_envs, env_retries=retries)


def outcome(results) -> list[tuple]:
    return [(r.episode, r.seed, r.success, r.length, r.num_replans, r.error is not None) for r in results]


def test_episodes_are_dealt_to_envs_as_they_free_up(monkeypatch) -> None:
    envs = ScriptedEnvs(2)
    results, records = scripted_runner(monkeypatch, envs).run(
        ZeroPolicy(), FixedChunk(h=2), [10, 11, 12, 13, 7]
    )
    assert envs.resets == [(0, 10), (1, 11), (0, 12), (1, 13), (0, 7)]
    assert outcome(results) == [
        (0, 10, True, 2, 1, False),
        (1, 11, False, 3, 2, False),
        (2, 12, True, 4, 2, False),
        (3, 13, False, 5, 3, False),
        (4, 7, False, 4, 2, False),
    ]
    assert [(r.env, r.episode, r.step) for r in records] == [
        (0, 0, 0), (1, 1, 0), (0, 2, 0), (1, 1, 2), (1, 3, 0),
        (0, 2, 2), (1, 3, 2), (0, 4, 0), (1, 3, 4), (0, 4, 2),
    ]  # fmt: skip


def test_an_episode_whose_worker_died_starts_over_on_its_env(monkeypatch, capsys) -> None:
    envs = ScriptedEnvs(2, dies=1, deaths=1)
    runner = scripted_runner(monkeypatch, envs)
    results, records = runner.run(ZeroPolicy(), FixedChunk(h=2), [10, 11, 12])
    assert envs.resets == [(0, 10), (1, 11), (1, 11), (0, 12)]
    assert outcome(results) == [
        (0, 10, True, 2, 1, False),
        (1, 11, False, 3, 2, False),
        (2, 12, True, 4, 2, False),
    ]
    assert [r.step for r in records if r.episode == 1] == [0, 2]  # the lost try's replan is gone
    assert runner.reruns == 1
    assert (
        "episode 1 (seed 11) lost its env worker (env worker died); re-running it (1/2)"
        in capsys.readouterr().out
    )


@pytest.mark.parametrize(
    "retries, next_env",
    [(0, 1), (1, 0)],  # no retry: the error ends episode 1 on step 1, before env 0 is free for episode 2
)
def test_an_episode_that_keeps_losing_its_worker_is_recorded_as_an_error(
    monkeypatch, retries, next_env
) -> None:
    envs = ScriptedEnvs(2, dies=1, deaths=retries + 1)
    runner = scripted_runner(monkeypatch, envs, retries)
    results, records = runner.run(ZeroPolicy(), FixedChunk(h=2), [10, 11, 12])
    assert envs.resets == [(0, 10), (1, 11)] + [(1, 11)] * retries + [(next_env, 12)]
    assert outcome(results) == [
        (0, 10, True, 2, 1, False),
        (1, 11, False, 1, 1, True),
        (2, 12, True, 4, 2, False),
    ]
    assert results[1].error.startswith("env worker died") and runner.reruns == retries
    assert sum(r.episode == 1 for r in records) == 1  # the last try's one replan


def test_run_is_a_short_function_of_named_steps_over_slots() -> None:
    """No closures over parallel per-env lists: the steps are named and each is short."""
    tree = ast.parse((ROOT / "vla" / "eval" / "rollout.py").read_text())
    functions = {
        node.name: node for node in ast.walk(tree) if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
    }
    run = functions["run"]
    assert run.end_lineno - run.lineno + 1 <= MAX_RUN_LINES, run.end_lineno - run.lineno + 1
    nested = [n.name for n in ast.walk(run) if isinstance(n, ast.FunctionDef) and n is not run]
    assert not nested, f"closures in RolloutRunner.run: {nested}"
    long = {
        k: n.end_lineno - n.lineno + 1
        for k, n in functions.items()
        if n.end_lineno - n.lineno >= MAX_FUNCTION_LINES
    }
    assert not long, long
