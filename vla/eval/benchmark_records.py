"""A benchmark root's per-episode records as data: <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv
and records.csv beside it. The pilot's choices (vla.protocol) and the report (vla.report) both read them,
so the reading lives below both."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vla.eval.records import read_episodes_csv, read_records_csv
from vla.types import EpisodeResult, ReplanRecord

BLOCK_GLOB = "*/*/seed*/noise*/*/episodes.csv*"
JOB_GLOB = "*/*/seed*/noise*/metrics*.job.json"  # an evaluation's job file (vla.scheduler.job_record)


@dataclass(frozen=True)
class Block:
    part: str
    condition: str
    train_seed: int
    noise_seed: int

    @property
    def seeds(self) -> tuple[int, int]:
        return (self.train_seed, self.noise_seed)


@dataclass
class Episode:
    block: Block
    result: EpisodeResult

    @property
    def key(self) -> tuple:
        return (self.block.condition, *self.block.seeds, self.result.task, self.result.seed)


RecordsByCell = dict[tuple[Block, str, str], list[ReplanRecord]]  # (block, task, strategy) -> replans


def is_benchmark_root(root: str | Path) -> bool:
    return any(Path(root).glob(BLOCK_GLOB))


def job_files(root: str | Path) -> dict[str, dict]:
    """Every evaluation's job file under `root` (a benchmark root or its records copy), by its path
    relative to `root`: the command it ran, and the fingerprint and making of each checkpoint it read
    (`inputs`, `cites`; absolute paths and mtimes in files written before fingerprints were portable)."""
    root = Path(root)
    found = {}
    for path in sorted(root.glob(JOB_GLOB)):
        try:
            record = json.loads(path.read_text())
        except ValueError as err:
            raise ValueError(f"{path}: not a job file (not JSON: {err})") from None
        if not isinstance(record, dict) or not isinstance(record.get("argv"), list):
            raise ValueError(f"{path}: not a job file (expected a mapping with an 'argv' list)")
        found[path.relative_to(root).as_posix()] = record
    return found


def load_benchmark(
    root: str | Path, parts: Sequence[str] | None = None
) -> tuple[list[Episode], RecordsByCell]:
    """Every <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under `root` (records.csv beside it),
    of the named parts only when `parts` is given (default: those of <root>/grid.json, if any). An episode
    found twice (two parts covering one block) is an error: it would be counted twice."""
    root = Path(root)
    if parts is None and (root / "grid.json").exists():
        parts = list(json.loads((root / "grid.json").read_text())["parts"])
    files = sorted(root.glob(BLOCK_GLOB))
    if parts is not None:
        files = [f for f in files if f.relative_to(root).parts[0] in parts]
    if not files:
        raise FileNotFoundError(
            f"no <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under {root}: "
            "point at a benchmark root (scripts/benchmark.py writes one)"
        )
    episodes: list[Episode] = []
    records: RecordsByCell = {}
    seen: dict[tuple, Path] = {}
    for path in files:
        task_dir, noise_dir, seed_dir, cond_dir, part_dir = path.parents[0:5]
        block = Block(part_dir.name, cond_dir.name, int(seed_dir.name[4:]), int(noise_dir.name[5:]))
        for r in read_episodes_csv(path):
            episode = Episode(block, r)
            if (episode.key, r.strategy) in seen:
                raise ValueError(
                    f"{path}: episode {episode.key} of {r.strategy} is also in {seen[(episode.key, r.strategy)]}: "
                    "two parts of the grid cover the same block"
                )
            seen[(episode.key, r.strategy)] = path
            episodes.append(episode)
        rec = task_dir / path.name.replace("episodes", "records")
        if rec.exists():
            for strategy, recs in read_records_csv(rec).items():
                records[(block, task_dir.name, strategy)] = recs
    return episodes, records
