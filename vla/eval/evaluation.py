"""Run a set of strategies on a set of tasks, paired on the same seeds: the engine behind the
rollout callback and scripts/evaluate.py. With a `resume_dir`, each finished (task, strategy) is
saved, so an interrupted evaluation picks up where it stopped."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vla.envs import EnvConfig
from vla.eval.rollout import RolloutRunner, episode_seeds
from vla.eval.rollout_config import MAX_NUM_ENVS, RolloutConfig, check_num_envs  # noqa: F401 (re-exported)
from vla.eval.stats import task_evaluation
from vla.inference.base import RolloutStrategy
from vla.types import EpisodeResult, ReplanRecord, TaskEvaluation
from vla.utils.io import atomic_path

PART_FORMAT = "vla.partial/1"


def env_workers(num_envs: int, episodes: int) -> int:
    """How many envs to build for `episodes` episodes: an env beyond one per episode would never run."""
    return max(1, min(num_envs, episodes))


class StrategyEvaluator:
    """The strategies on the tasks of `env_cfgs` (`RolloutConfig.env_configs`), rolled out as `rollout` says."""

    def __init__(
        self,
        env_cfgs: Sequence[EnvConfig],
        strategies: Mapping[str, RolloutStrategy],
        rollout: RolloutConfig | None = None,
    ) -> None:
        self.rollout = RolloutConfig() if rollout is None else rollout
        if not isinstance(self.rollout, RolloutConfig):
            raise ValueError(f"rollout is {type(self.rollout).__name__}, expected a RolloutConfig")
        if not strategies:
            raise ValueError("no strategies to evaluate: select at least one strategy=...")
        for name, strategy in strategies.items():
            if not isinstance(strategy, RolloutStrategy):
                raise ValueError(
                    f"strategies.{name} is {type(strategy).__name__}, expected a RolloutStrategy"
                )
            strategy.name = name
        self.reference = self.rollout.reference or next(iter(strategies))
        if self.reference not in strategies:
            raise ValueError(f"reference={self.reference!r} is not among the strategies {list(strategies)}")
        self.env_cfgs, self.strategies = list(env_cfgs), dict(strategies)
        self.num_episodes, self.seed = self.rollout.num_episodes, self.rollout.seed
        self._runners: dict[str, RolloutRunner] = {}

    def runner(self, cfg: EnvConfig, episodes: int | None = None) -> RolloutRunner:
        """The envs of `cfg.task`, made on first use and shared by all strategies: as many as `num_envs`,
        but never more than the `episodes` each strategy runs there (default: all of them)."""
        if cfg.task not in self._runners:
            self._runners[cfg.task] = RolloutRunner(
                cfg,
                env_workers(self.rollout.num_envs, self.num_episodes if episodes is None else episodes),
                rollout=self.rollout,
            )
        return self._runners[cfg.task]

    def run(
        self,
        policy,
        resume_dir: str | Path | None = None,
        progress: bool | None = None,
        shard: tuple[int, int] = (0, 1),
        video_dir: str | Path | None = None,
        block_log: bool = False,
        run_key: str | None = None,
    ) -> dict[str, TaskEvaluation]:
        """{task: TaskEvaluation} for every task; `block_log` prints a line per finished block. The first
        `rollout.video_episodes` of each strategy are filmed into `video_dir/<task>/`; `progress` (default
        `rollout.progress`) shows a bar per block.

        `shard=(rank, world_size)` runs episodes rank, rank + world_size, ... only (DDP); gather the
        shards' results and records with `merge_shards`. `run_key` names the run whose parts `resume_dir`
        holds (scripts/evaluate.py's evaluation key): each saved part carries it in its digest, and a part
        of another run, or one edited since, is refused rather than resumed."""
        rank, world = shard
        video_episodes = self.rollout.video_episodes
        if video_episodes and video_dir is None:
            raise ValueError(f"video_episodes={video_episodes}: filming needs a video_dir to write into")
        progress = self.rollout.progress if progress is None else progress
        out = {}
        blocks = len(self.env_cfgs) * len(self.strategies)
        per_block = len(range(self.num_episodes)[rank::world])
        clock = BlockClock(blocks, per_block, quiet=not block_log or rank != 0)
        for cfg in self.env_cfgs:
            all_seeds = episode_seeds(cfg.task, self.num_episodes, self.seed)
            seeds = all_seeds[rank::world]
            results: list[EpisodeResult] = []
            records: dict[str, list[ReplanRecord]] = {}
            for name, strategy in self.strategies.items():
                part = None if resume_dir is None else Path(resume_dir) / f"{cfg.task}__{name}.json"
                block = PartOf(run_key, cfg.task, name)
                saved = part is not None and part.exists()
                episodes, recs = _load_part(part, block, seeds) if saved else ([], [])
                errored = {r.seed for r in episodes if r.error}  # a rerun tries those again
                todo = [s for s in seeds if s in errored] if episodes else seeds
                if todo:
                    started = time.monotonic()
                    new, new_recs = self.runner(cfg, per_block).run(
                        policy,
                        strategy,
                        todo,
                        progress=progress,
                        video_episodes=video_episodes if rank == 0 and todo is seeds else 0,
                        video_dir=None if video_dir is None else Path(video_dir) / cfg.task,
                        noise_seed=self.rollout.noise_seed,
                    )
                    for r in new:  # the runner numbers its episodes from 0: restore global indices
                        r.episode = all_seeds.index(r.seed)
                    index = {i: all_seeds.index(s) for i, s in enumerate(todo)}
                    for rec in new_recs:
                        rec.episode = index[rec.episode]
                    episodes = sorted(
                        [r for r in episodes if r.seed not in errored] + new, key=lambda r: r.episode
                    )
                    redone = {all_seeds.index(s) for s in errored}
                    recs = [rec for rec in recs if rec.episode not in redone] + new_recs
                    if part is not None:
                        _save_part(part, block, episodes, recs)
                    clock.ran(f"{cfg.task} / {name}", len(todo), time.monotonic() - started)
                else:
                    clock.skipped()
                results += episodes
                records[name] = recs
            out[cfg.task] = task_evaluation(cfg.task, results, records, self.reference)
            if len(self.env_cfgs) > 1 and cfg.task in self._runners:  # one task's envs in memory at a time
                self._runners.pop(cfg.task).close()  # (a training callback kept 10 LIBERO tasks' 50: 21 GB)
        return out

    def close(self) -> None:
        for runner in self._runners.values():
            runner.close()
        self._runners.clear()


class BlockClock:
    """One line per finished (task, strategy) block with the time left at this run's pace per episode (a
    rerun that retries a few errored episodes does not pass for a whole block): a long evaluation whose
    progress bars are off (a benchmark's job logs) still says where it is."""

    def __init__(self, total: int, episodes_per_block: int, quiet: bool = False) -> None:
        self.total, self.episodes_per_block, self.quiet = total, episodes_per_block, quiet
        self.done, self.run_episodes, self.run_seconds = 0, 0, 0.0

    def skipped(self) -> None:  # saved by an earlier run: counted, not timed
        self.done += 1

    def ran(self, block: str, episodes: int, seconds: float) -> str:
        self.done += 1
        self.run_episodes += episodes
        self.run_seconds += seconds
        left = self.total - self.done
        pace = self.run_seconds / max(self.run_episodes, 1) * left * self.episodes_per_block
        line = f"block {self.done}/{self.total} done: {block}, {episodes} episodes in {seconds:.0f} s"
        line += f"; {left} left, about {_duration(pace)} at this run's pace" if left else "; the last one"
        if not self.quiet:
            print(line, flush=True)
        return line


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 60:.0f} min" if seconds >= 60 else f"{seconds:.0f} s"


def merge_shards(shards: Sequence[dict[str, TaskEvaluation]], reference: str) -> dict[str, TaskEvaluation]:
    """Combine `run(..., shard=(r, w))` outputs of all ranks into one evaluation."""
    merged = {}
    for task in shards[0]:
        results = sorted((r for s in shards for r in s[task].results), key=lambda r: (r.strategy, r.episode))
        order = list(dict.fromkeys(r.strategy for s in shards for r in s[task].results))
        results.sort(key=lambda r: order.index(r.strategy))
        records = {
            name: [rec for s in shards for rec in s[task].records[name]] for name in shards[0][task].records
        }
        merged[task] = task_evaluation(task, results, records, reference)
    return merged


def flatten_metrics(ev: TaskEvaluation, prefix: str = "val") -> dict[str, float]:
    """Scalar metrics of one task's evaluation, keyed `<prefix>/<task>/<strategy>/<metric>`."""
    metrics: dict[str, float] = {}
    for name, row in ev.summary.items():
        key = f"{prefix}/{ev.task}/{name}"
        for metric in (
            "success_rate",
            "success_low",
            "success_high",
            "mean_length",
            "samples_per_episode",
            "errors",
            "dropped_pairs",
        ):
            metrics[f"{key}/{metric}"] = float(row[metric])
        records = ev.records.get(name) or []
        if records:
            metrics[f"{key}/mean_chunk_size"] = float(np.mean([r.chunk_size for r in records]))
            metrics[f"{key}/ms_per_inference"] = float(np.mean([r.ms for r in records]))
        if name in ev.comparisons:
            for metric in ("difference", "a_only", "b_only", "p_value"):
                metrics[f"{key}/vs_reference_{metric}"] = float(ev.comparisons[name][metric])
    return metrics


class PartOf(NamedTuple):
    """The run (its key, None where the caller names none) and block a saved part belongs to."""

    key: str | None
    task: str
    strategy: str


def _part_digest(block: PartOf, results: object, records: object) -> str:
    """sha256 over the part's run key, block and rows: ties the rows to the run that wrote them."""
    body = {**block._asdict(), "results": results, "records": records}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _save_part(path: Path, block: PartOf, results: list[EpisodeResult], records: list[ReplanRecord]) -> None:
    rows = json.loads(  # as they read back, so the digest is over what a reader sees
        json.dumps(
            {
                "results": [dataclasses.asdict(r) for r in results],
                "records": [dataclasses.asdict(r) for r in records],
            }
        )
    )
    digest = _part_digest(block, rows["results"], rows["records"])
    payload = {"format": PART_FORMAT, **block._asdict(), "digest": digest, **rows}
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(payload))


def _load_part(
    path: Path, block: PartOf, seeds: Sequence[int]
) -> tuple[list[EpisodeResult], list[ReplanRecord]]:
    """A saved part of an interrupted evaluation, only if it is this run's block, unedited, with this
    block's seeds; a damaged, foreign or forged one is named, with what to do about it."""
    hint = f"delete {path} and rerun the same command to run those episodes again"
    payload = _read_part(path, hint)
    _check_part_origin(path, payload, block, hint)
    try:
        episodes = [EpisodeResult(**r) for r in payload["results"]]
        records = [ReplanRecord(**r) for r in payload["records"]]
    except (KeyError, TypeError) as err:
        raise ValueError(
            f"{path}: a saved part of an evaluation that lacks or mistypes {err} (expected 'results' and "
            f"'records' lists of episode and replan rows); {hint}"
        ) from None
    _check_part_episodes(path, episodes, block, seeds, hint)
    return episodes, records


def _read_part(path: Path, hint: str) -> dict:
    try:
        payload = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(
            f"{path}: a saved part of an evaluation that is not valid JSON ({err}); {hint}"
        ) from None
    if not isinstance(payload, dict):
        raise ValueError(
            f"{path}: a saved part of an evaluation holds a JSON {type(payload).__name__}, expected an "
            f"object; {hint}"
        )
    return payload


def _check_part_origin(path: Path, payload: dict, block: PartOf, hint: str) -> None:
    """The part names this run and block, and its digest matches its rows: else it is refused."""
    if payload.get("format") != PART_FORMAT or "digest" not in payload:
        raise ValueError(
            f"{path}: a saved part without the {PART_FORMAT} digest that ties it to its run (written by "
            f"an older vla, or not by vla): refusing to resume from it; {hint}"
        )
    found = PartOf(payload.get("key"), payload.get("task"), payload.get("strategy"))
    if found != block:
        raise ValueError(
            f"{path}: a saved part of another run (key {found.key!r}, {found.task} / {found.strategy}), "
            f"not of this one (key {block.key!r}, {block.task} / {block.strategy}): refusing to resume "
            f"from it; {hint}"
        )
    if payload["digest"] != _part_digest(block, payload.get("results"), payload.get("records")):
        raise ValueError(
            f"{path}: a saved part whose rows do not match its digest (edited since it was written): "
            f"refusing to resume from it; {hint}"
        )


def _check_part_episodes(
    path: Path, episodes: list[EpisodeResult], block: PartOf, seeds: Sequence[int], hint: str
) -> None:
    """One episode per seed of this block, each of its task and strategy: a part of another run (a
    different seed or episode count, where no run key says so) is refused."""
    rows = sorted((r.seed, r.task, r.strategy) for r in episodes)
    if rows != sorted((s, block.task, block.strategy) for s in seeds):
        raise ValueError(
            f"{path}: a saved part of another run: it holds episodes of seeds "
            f"{sorted(r.seed for r in episodes)} of {sorted({(r.task, r.strategy) for r in episodes})}, "
            f"this run's {block.task} / {block.strategy} has seeds {sorted(seeds)}; {hint}"
        )
