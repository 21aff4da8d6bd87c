"""A dying env worker is an infrastructure fault, not a policy failure: the episode is re-run from its seed
on a fresh worker and the results equal an uninterrupted run; a worker that dies at start-up is started
again; an episode that keeps failing is recorded as an error, left out of every pair and counted, and a
rerun of the evaluation tries it again."""

from __future__ import annotations

from pathlib import Path

import pytest

import vla.eval.rollout as rollout
from tests.helpers import ScriptedLiftPolicy
from vla.envs import EnvConfig
from vla.envs.vector import SubprocEnvs
from vla.eval.evaluation import StrategyEvaluator, flatten_metrics
from vla.eval.rollout import RolloutRunner, episode_seeds
from vla.eval.rollout_config import RolloutConfig
from vla.inference.strategies import FixedChunk
from vla.report.tables import success_table_markdown

ENV = EnvConfig(task="Lift", max_steps=60)
SEEDS = episode_seeds("Lift", 6)


class KillWorker(FixedChunk):
    """FixedChunk that kills env worker `env` when it is about to take step `step` (`times` times)."""

    def __init__(self, runner: RolloutRunner, env: int = 1, step: int = 10, times: int = 1, **kw) -> None:
        super().__init__(**kw)
        self.runner, self.env, self.step, self.left = runner, env, step, times

    def act(self, policy, obs, active, steps):
        if self.left and self.env in active and steps[active.index(self.env)] == self.step:
            self.left -= 1
            self.runner.envs.procs[self.env].kill()
        return super().act(policy, obs, active, steps)


def outcome(results, records) -> tuple[list, list]:
    return (
        [(r.seed, r.success, r.length, r.num_replans, r.num_samples, r.error) for r in results],
        [(r.episode, r.step, r.chunk_size) for r in sorted(records, key=lambda r: (r.episode, r.step))],
    )


@pytest.fixture(scope="module")
def uninterrupted() -> tuple[list, list]:
    runner = RolloutRunner(ENV, num_envs=2, subprocess=True)
    try:
        return outcome(*runner.run(ScriptedLiftPolicy(), FixedChunk(h=4, name="fixed_h4"), SEEDS))
    finally:
        runner.close()


@pytest.mark.slow  # an integration run (make test-slow / test-all); the crash contract's fast test is tests/test_rollout.py
def test_the_scripted_policy_both_succeeds_and_fails(uninterrupted) -> None:
    successes = sum(row[1] for row in uninterrupted[0])
    assert 0 < successes < len(SEEDS)  # so equal counts below mean something


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_a_worker_killed_mid_rollout_changes_nothing(uninterrupted) -> None:
    runner = RolloutRunner(ENV, num_envs=2, subprocess=True)
    try:
        results, records = runner.run(ScriptedLiftPolicy(), KillWorker(runner, h=4, name="fixed_h4"), SEEDS)
        assert runner.reruns == 1 and runner.envs.restarts == 1
    finally:
        runner.close()
    assert outcome(results, records) == uninterrupted


class DiesAtStartOnce(SubprocEnvs):
    """Worker 0's first process is killed while its env is being built."""

    killed = 0

    def _launch(self, i: int) -> None:
        super()._launch(i)
        if i == 0 and not DiesAtStartOnce.killed:
            DiesAtStartOnce.killed += 1
            self.procs[i].kill()


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_a_worker_killed_at_start_up_is_started_again(uninterrupted, monkeypatch) -> None:
    made = []

    def make_envs(cfg, num_envs, subprocess=False, timeout_s=120.0):
        made.append(DiesAtStartOnce(cfg, num_envs, timeout_s))
        return made[-1]

    monkeypatch.setattr(rollout, "make_envs", make_envs)
    evaluator = StrategyEvaluator(
        [ENV], {"fixed_h4": FixedChunk(h=4)}, RolloutConfig(len(SEEDS), num_envs=2, subprocess=True)
    )
    try:
        ev = evaluator.run(ScriptedLiftPolicy(), progress=False)["Lift"]
    finally:
        evaluator.close()
    assert made[0].failed_starts == 1
    assert outcome(ev.results, ev.records["fixed_h4"]) == uninterrupted


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_an_episode_that_keeps_failing_is_left_out_then_retried(uninterrupted, tmp_path: Path) -> None:
    evaluator = StrategyEvaluator(
        [ENV],
        {"fixed_h4": FixedChunk(h=4), "fixed": FixedChunk(h=8)},
        RolloutConfig(len(SEEDS), num_envs=2, subprocess=True),
    )
    resume = tmp_path / "partial"
    try:
        runner = evaluator.runner(ENV)
        runner.env_retries = 1
        # env 1's first episode is SEEDS[1]: killed at step 10 on both of its tries
        evaluator.strategies["fixed_h4"] = KillWorker(runner, times=2, h=4, name="fixed_h4")
        ev = evaluator.run(ScriptedLiftPolicy(), resume_dir=resume, progress=False)["Lift"]
        errored = [r for r in ev.results if r.error]
        assert [(r.strategy, r.seed) for r in errored] == [("fixed_h4", SEEDS[1])]
        for name in ("fixed_h4", "fixed"):  # the pair is gone from both rows, and counted
            row = ev.summary[name]
            assert row["episodes"] == len(SEEDS) - 1 and row["dropped_pairs"] == 1
        assert ev.summary["fixed_h4"]["errors"] == 1 and ev.summary["fixed"]["errors"] == 0
        assert ev.comparisons["fixed"]["n_pairs"] == len(SEEDS) - 1
        metrics = flatten_metrics(ev, prefix="eval")
        assert metrics["eval/Lift/fixed_h4/errors"] == 1 and metrics["eval/Lift/fixed/dropped_pairs"] == 1
        table = success_table_markdown(ev.summary, "fixed_h4", ev.comparisons)
        assert "1 episode pair(s) left out of every row" in table and "fixed_h4: 1" in table
        kept = [r for r in ev.results if r.strategy == "fixed_h4" and not r.error]
        assert outcome(kept, [])[0] == [row for row in uninterrupted[0] if row[0] != SEEDS[1]]

        # a rerun of the same evaluation re-runs the errored episode only, and reuses the rest
        evaluator.strategies["fixed_h4"] = FixedChunk(h=4, name="fixed_h4")
        again = evaluator.run(ScriptedLiftPolicy(), resume_dir=resume, progress=False)["Lift"]
    finally:
        evaluator.close()
    assert not any(r.error for r in again.results) and again.summary["fixed_h4"]["dropped_pairs"] == 0
    h4 = [r for r in again.results if r.strategy == "fixed_h4"]
    assert outcome(h4, again.records["fixed_h4"]) == uninterrupted
