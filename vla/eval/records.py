"""The raw records of an evaluation on disk: one CSV row per episode and one per replan, so that every
number and figure can be recomputed without rerunning rollouts. Written to a temporary sibling and
renamed: an interrupted run never leaves a truncated CSV that a later aggregation would read as complete.
Files ending in .gz (the copies kept beside a report) are read transparently."""

from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import os
from collections.abc import Sequence
from pathlib import Path

from vla.types import EpisodeResult, ReplanRecord
from vla.utils.io import atomic_path

RECORD_COLUMNS = (
    "task",
    "strategy",
    "env",
    "episode",
    "inference",
    "step",
    "chunk_size",
    "num_samples",
    "ms",
    "h_entropy",
    "xi",
    "bound",
    "entropy",
    "extra",
)
_AAC_KEYS = ("h_entropy", "xi", "bound", "entropy")
EPISODE_COLUMNS = tuple(f.name for f in dataclasses.fields(EpisodeResult))


# Replan records ------------------------------------------------------------------------------------------
def write_records_csv(
    records_by_strategy: dict[str, Sequence[ReplanRecord]], task: str, path: str | os.PathLike
) -> Path:
    """One row per replan of every strategy (the heatmap's data). AAC's h_entropy, xi, bound get their own
    columns and its E(t) curve a ';'-joined column; any other extras go to `extra` as JSON. Empty cells
    where a strategy does not record a field."""
    final = Path(path)
    with atomic_path(final) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(RECORD_COLUMNS)
        for strategy, records in records_by_strategy.items():
            for r in records:
                extra = dict(r.extra)
                entropy = extra.pop("entropy", None)
                h_entropy, xi, bound = (extra.pop(k, None) for k in _AAC_KEYS[:3])
                writer.writerow(
                    [
                        task,
                        strategy,
                        r.env,
                        r.episode,
                        r.inference,
                        r.step,
                        r.chunk_size,
                        r.num_samples,
                        repr(float(r.ms)),
                        "" if h_entropy is None else int(h_entropy),
                        "" if xi is None else int(xi),
                        "" if bound is None else bound,
                        "" if entropy is None else ";".join(repr(float(e)) for e in entropy),
                        json.dumps(extra, sort_keys=True) if extra else "",
                    ]
                )
    return final


def open_csv(path: str | os.PathLike):
    """A CSV for reading, gzip-compressed when its name ends in .gz (the records kept beside a report)."""
    if str(path).endswith(".gz"):
        return gzip.open(path, "rt", newline="")
    return open(path, newline="")


def read_records_csv(path: str | os.PathLike) -> dict[str, list[ReplanRecord]]:
    """The inverse of `write_records_csv` (per strategy, in file order), to redraw figures from disk."""
    out: dict[str, list[ReplanRecord]] = {}
    with open_csv(path) as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != RECORD_COLUMNS:
            raise ValueError(f"{path}: expected columns {RECORD_COLUMNS}, got {reader.fieldnames}")
        for row in reader:
            extra = json.loads(row["extra"]) if row["extra"] else {}
            for key in ("h_entropy", "xi"):
                if row[key] != "":
                    extra[key] = int(row[key])
            if row["bound"] != "":
                extra["bound"] = row["bound"]
            if row["entropy"] != "":
                extra["entropy"] = [float(e) for e in row["entropy"].split(";")]
            out.setdefault(row["strategy"], []).append(
                ReplanRecord(
                    env=int(row["env"]),
                    episode=int(row["episode"]),
                    inference=int(row["inference"]),
                    step=int(row["step"]),
                    chunk_size=int(row["chunk_size"]),
                    num_samples=int(row["num_samples"]),
                    ms=float(row["ms"]),
                    extra=extra,
                )
            )
    return out


# Episodes ------------------------------------------------------------------------------------------------
def write_episodes_csv(results: Sequence[EpisodeResult], path: str | os.PathLike) -> Path:
    """One row per episode, the EpisodeResult fields as columns (error None is an empty cell): the input
    of every success table and paired test, so these can be recomputed or pooled across runs."""
    final = Path(path)
    with atomic_path(final) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(EPISODE_COLUMNS)
        for r in results:
            row = dataclasses.asdict(r)
            row["success"] = bool(row["success"])
            row["error"] = "" if row["error"] is None else row["error"]
            writer.writerow([row[c] for c in EPISODE_COLUMNS])
    return final


def read_episodes_csv(path: str | os.PathLike) -> list[EpisodeResult]:
    """The inverse of `write_episodes_csv` (an empty error cell reads back as None)."""
    results = []
    with open_csv(path) as f:
        reader = csv.DictReader(f)
        columns = tuple(reader.fieldnames or ())
        if columns not in (EPISODE_COLUMNS, EPISODE_COLUMNS[:-1]):  # files from before `perturbations` too
            raise ValueError(f"{path}: expected columns {EPISODE_COLUMNS}, got {reader.fieldnames}")
        for line, row in enumerate(reader, start=2):
            if row["success"] not in ("True", "False"):
                raise ValueError(f"{path}:{line}: success must be True or False, got {row['success']!r}")
            results.append(
                EpisodeResult(
                    task=row["task"],
                    strategy=row["strategy"],
                    episode=int(row["episode"]),
                    seed=int(row["seed"]),
                    success=row["success"] == "True",
                    length=int(row["length"]),
                    num_replans=int(row["num_replans"]),
                    num_samples=int(row["num_samples"]),
                    error=row["error"] or None,
                    perturbations=row.get("perturbations", ""),
                )
            )
    return results


# What the records cannot say ------------------------------------------------------------------------------
DESCRIPTION = "evaluation.json"


def write_description(
    out_dir: str | os.PathLike, horizon: int, strategies: dict[str, dict], reference: str
) -> Path:
    """<out_dir>/evaluation.json: the policy horizon and each strategy's `describe()` (kind, h, N, ...), so
    a report knows what a strategy is from the data, never from its name."""
    path = Path(out_dir) / DESCRIPTION
    with atomic_path(path) as tmp:
        tmp.write_text(
            json.dumps({"horizon": horizon, "reference": reference, "strategies": strategies}, indent=1)
        )
    return path


def read_description(path: str | os.PathLike) -> dict:
    path = Path(path)
    payload = json.loads(path.read_text())
    missing = [k for k in ("horizon", "strategies") if k not in payload]
    if missing:
        raise ValueError(f"{path}: lacks {missing}; expected the keys horizon, reference, strategies")
    return payload
