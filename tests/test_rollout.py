from __future__ import annotations

import numpy as np
import pytest
import torch

from vla.envs import EnvConfig
from vla.eval.rollout import RolloutRunner, episode_seeds
from vla.eval.rollout_config import RolloutConfig
from vla.eval.stats import summarize, wilson_interval
from vla.inference.strategies import FixedChunk
from vla.policy import ChunkSamples
from vla.report.tables import success_table_markdown


class StepCounterPolicy:
    """Chunks whose entries count steps within the chunk: shows what the queue executes."""

    horizon, action_dim, training = 8, 7, False

    def sample_chunks(self, obs, num_samples=1, *, seeds=None, noise=None):
        batch = next(iter(obs.values())).shape[0]
        raw = (
            torch.arange(self.horizon, dtype=torch.float64)
            .view(1, 1, -1, 1)
            .expand(batch, num_samples, -1, 7)
        )
        return ChunkSamples(raw.clone(), raw.clone() * 0.01)

    def eval(self):
        return self

    def train(self, mode=True):
        return self


def test_fixed_chunk_replans_every_h_steps() -> None:
    strategy = FixedChunk(h=3)
    strategy.start(2)
    strategy.reset_env(0, 0, 11)
    strategy.reset_env(1, 0, 12)
    policy = StepCounterPolicy()
    obs = {"x": np.zeros((2, 1))}
    executed = [strategy.act(policy, obs, [0, 1], [t, t])[:, 0] for t in range(7)]
    assert [round(a[0] * 100) for a in executed] == [0, 1, 2, 0, 1, 2, 0]
    assert [r.step for r in strategy.records if r.env == 0] == [0, 3, 6]
    assert all(r.chunk_size == 3 and r.num_samples == 1 for r in strategy.records)
    with pytest.raises(ValueError):
        FixedChunk(h=0)


def test_rollouts_are_paired_and_reproducible() -> None:
    runner = RolloutRunner(EnvConfig(task="Lift", max_steps=12), num_envs=2)
    seeds = episode_seeds("Lift", 3)
    assert seeds == episode_seeds("Lift", 3) and len(set(seeds)) == 3
    res_a, records = runner.run(StepCounterPolicy(), FixedChunk(h=4, name="a"), seeds)
    res_b, _ = runner.run(StepCounterPolicy(), FixedChunk(h=4, name="b"), seeds)
    assert [r.seed for r in res_a] == seeds == [r.seed for r in res_b]
    assert [r.length for r in res_a] == [12, 12, 12] == [r.length for r in res_b]
    assert {r.episode for r in records} == {0, 1, 2}
    summary = summarize(res_a + res_b)
    assert list(summary) == ["a", "b"] and summary["a"]["episodes"] == 3
    assert summary["a"]["samples_per_episode"] == 3.0  # ceil(12 / 4) replans, 1 sample each
    assert "| **a** | 0/3 |" in success_table_markdown(summary)  # all tie at 0/3: every row is best
    runner.close()


def test_wilson_interval_known_values() -> None:
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.4902, abs=1e-3) and high == pytest.approx(0.9433, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError):
        wilson_interval(11, 10)


def test_subprocess_workers_match_in_process_and_survive_a_crash() -> None:
    from vla.envs.vector import SubprocEnvs

    seeds = episode_seeds("Lift", 3)
    local = RolloutRunner(EnvConfig(task="Lift", max_steps=10), num_envs=1)
    expected, _ = local.run(StepCounterPolicy(), FixedChunk(h=4, name="a"), seeds)
    local.close()
    workers = RolloutRunner(EnvConfig(task="Lift", max_steps=10), num_envs=2, subprocess=True)
    try:
        got, _ = workers.run(StepCounterPolicy(), FixedChunk(h=4, name="a"), seeds)
        assert [(r.seed, r.length, r.success) for r in got] == [
            (r.seed, r.length, r.success) for r in expected
        ]
        envs: SubprocEnvs = workers.envs
        assert envs.instruction == workers.instruction == "lift the red cube"  # as the workers' envs say
        obs_a = envs.reset(0, 123)
        envs.procs[1].kill()  # a crashed worker: its episode becomes an error, then it is replaced
        results = envs.step([0, 1], np.zeros((2, 7)))
        assert "error" in results[1][3] and results[1][2] is True and "error" not in results[0][3]
        assert envs.restarts == 1
        np.testing.assert_allclose(envs.reset(1, 123)["cube_pos"], obs_a["cube_pos"])
    finally:
        workers.close()


def test_sharded_evaluation_merges_to_the_whole() -> None:
    """DDP shards (rank, world) cover the episodes once each and merge to the unsharded evaluation."""
    from vla.eval.evaluation import StrategyEvaluator, merge_shards

    cfg = EnvConfig(task="Lift", max_steps=8)
    evaluator = StrategyEvaluator([cfg], {"a": FixedChunk(h=4), "b": FixedChunk(h=2)}, RolloutConfig(5))
    whole = evaluator.run(StepCounterPolicy(), progress=False)["Lift"]
    shards = [evaluator.run(StepCounterPolicy(), progress=False, shard=(r, 2)) for r in range(2)]
    evaluator.close()
    merged = merge_shards(shards, "a")["Lift"]
    key = lambda r: (r.strategy, r.episode, r.seed, r.length, r.num_samples)  # noqa: E731
    assert sorted(map(key, merged.results)) == sorted(map(key, whole.results))
    assert merged.summary == whole.summary
    assert sorted((r.episode, r.step) for r in merged.records["b"]) == sorted(
        (r.episode, r.step) for r in whole.records["b"]
    )


def test_perturbations_reach_rollouts_identically_for_every_strategy() -> None:
    import json

    cfg = {"displace_prob": 1.0, "displace_window": [2, 3], "displace_only_if_free": False}
    runner = RolloutRunner(EnvConfig(task="Lift", max_steps=6), num_envs=2, perturbation=cfg)
    seeds = episode_seeds("Lift", 2)
    a, _ = runner.run(StepCounterPolicy(), FixedChunk(h=4, name="a"), seeds)
    b, _ = runner.run(StepCounterPolicy(), FixedChunk(h=2, name="b"), seeds)
    runner.close()
    events = [json.loads(r.perturbations) for r in a]
    assert all(e and e[0]["kind"] == "displace" and e[0]["applied"] for e in events)
    assert [r.perturbations for r in a] == [r.perturbations for r in b]  # paired: the same draws
    assert events[0][0]["offset"] != events[1][0]["offset"]


def test_rollout_videos_are_written(tmp_path) -> None:
    import imageio.v3 as iio

    runner = RolloutRunner(EnvConfig(task="Lift", max_steps=5, video_camera="agentview", video_size=32))
    runner.run(
        StepCounterPolicy(),
        FixedChunk(h=4, name="a"),
        episode_seeds("Lift", 2),
        video_episodes=1,
        video_dir=tmp_path,
    )
    runner.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_ep000.mp4"]
    frames = iio.imread(tmp_path / "a_ep000.mp4")
    assert frames.shape == (6, 32, 32, 3)  # the reset frame and one per step
    with pytest.raises(ValueError, match="video_camera"):
        RolloutRunner(EnvConfig(task="Lift", max_steps=5)).run(
            StepCounterPolicy(), FixedChunk(h=4), [1], video_episodes=1, video_dir=tmp_path
        )


def test_a_resumed_evaluation_logs_each_block_it_runs_with_the_time_left(tmp_path, capsys) -> None:
    from vla.eval.evaluation import BlockClock, StrategyEvaluator

    cfg = EnvConfig(task="Lift", max_steps=8)
    strategies = {"a": FixedChunk(h=4), "b": FixedChunk(h=2)}
    evaluator = StrategyEvaluator([cfg], strategies, RolloutConfig(2))
    evaluator.run(StepCounterPolicy(), resume_dir=tmp_path, progress=False)  # no block_log: silent
    assert "block" not in capsys.readouterr().out
    (tmp_path / "Lift__b.json").unlink()  # as if killed during block b
    evaluator.run(StepCounterPolicy(), resume_dir=tmp_path, progress=False, block_log=True)
    (line,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("block")]
    assert line.startswith("block 2/2 done: Lift / b, 2 episodes in ") and line.endswith("; the last one")
    evaluator.run(StepCounterPolicy(), progress=False, shard=(1, 2), block_log=True)  # rank 1 stays quiet
    evaluator.close()
    assert "block" not in capsys.readouterr().out

    clock = BlockClock(5, 50, quiet=True)
    clock.skipped()
    assert clock.ran("t / a", 50, 300.0).endswith("; 3 left, about 15 min at this run's pace")
    assert clock.ran("t / b", 2, 12.0).endswith("; 2 left, about 10 min at this run's pace")  # a retry
    assert clock.ran("t / c", 50, 7188.0).endswith("; 1 left, about 1.0 h at this run's pace")
    assert BlockClock(2, 5).ran("t / a", 5, 3.0).endswith("; 1 left, about 3 s at this run's pace")


class InstructionRecorder(StepCounterPolicy):
    """Remembers the instructions and states it was asked to act on."""

    def __init__(self) -> None:
        self.instructions: list[str] = []
        self.states: list[np.ndarray] = []

    def sample_chunks(self, obs, num_samples=1, *, seeds=None, noise=None):
        self.instructions += list(obs["instruction"])
        self.states.append(np.asarray(obs["object_state"]).copy())
        arrays = {k: v for k, v in obs.items() if k != "instruction"}
        return super().sample_chunks(arrays, num_samples, seeds=seeds, noise=noise)


def test_a_wrong_instruction_changes_the_words_the_policy_reads_and_nothing_else() -> None:
    from vla.envs.libero_tasks import LIBERO_TASKS

    runs = {}
    for shift in (0, 1, 11):
        runner = RolloutRunner(
            EnvConfig(task="libero_goal-9", max_steps=12),
            num_envs=1,
            perturbation={"instruction_shift": shift},
        )
        policy = InstructionRecorder()
        results, _ = runner.run(policy, FixedChunk(h=1, name="h1"), [3])
        runner.close()
        runs[shift] = (policy, results)
    said = {shift: set(policy.instructions) for shift, (policy, _) in runs.items()}
    assert said[0] == {LIBERO_TASKS["libero_goal-9"].instruction}
    assert said[1] == said[11] == {LIBERO_TASKS["libero_goal-0"].instruction}  # cyclic within the suite
    nominal, wrong = runs[0][0], runs[1][0]
    assert len(nominal.states) == len(wrong.states) > 0
    for a, b in zip(nominal.states, wrong.states, strict=True):  # the same scene, step by step
        np.testing.assert_array_equal(a, b)
    assert runs[0][1][0].length == runs[1][1][0].length


def test_a_wrong_instruction_needs_a_suite_and_a_shift_of_at_least_zero() -> None:
    from vla.envs.perturb import PerturbationConfig

    with pytest.raises(ValueError, match="instruction_shift: 'Lift' is not a LIBERO task"):
        RolloutRunner(EnvConfig(task="Lift", max_steps=4), perturbation={"instruction_shift": 1})
    for bad in (-1, True, 1.5):
        with pytest.raises(ValueError, match="instruction_shift must be an integer >= 0"):
            PerturbationConfig(instruction_shift=bad)
    assert (
        PerturbationConfig(instruction_shift=2).active
        and not PerturbationConfig(instruction_shift=2).physical
    )
