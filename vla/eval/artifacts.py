"""What an evaluation leaves on disk: raw per-episode and per-replan CSVs (so every number and figure can
be recomputed without rerunning rollouts), a markdown success table with paired tests, and the figures.

Every file is written to a temporary sibling and renamed (`atomic_path`): an interrupted run never leaves
a truncated CSV that a later aggregation would read as complete.
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import json
import os
import re
from collections.abc import Sequence
from pathlib import Path

from vla.eval.plots import (
    chunk_size_heatmap,
    entropy_curves,
    fixed_chunk_size,
    success_bars,
    success_vs_chunk_size,
)
from vla.eval.report import summarize
from vla.eval.rollout import EpisodeResult
from vla.eval.stats import holm_bonferroni, paired_comparison
from vla.inference.strategies import ReplanRecord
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


# Success table -------------------------------------------------------------------------------------------
def _fmt_p(p: float) -> str:
    """Three decimals, but three significant digits below 0.1, where the 0.05 threshold lives."""
    return "<0.001" if p < 0.001 else f"{p:.3g}" if p < 0.1 else f"{p:.3f}"


def success_table_markdown(
    summary: dict[str, dict],
    reference: str | None = None,
    comparisons: dict[str, dict] | None = None,
    title: str = "",
) -> str:
    """The evaluation's headline table, as `report.summarize` rows; the best rate (ties included) in bold.

    With a reference strategy, each other row gets its paired comparison against it
    (`comparisons[name] = paired_comparison(results_name, results_reference)`): the difference in
    percentage points, the discordant pairs (wins: only this strategy succeeded; losses: only the
    reference did), the exact McNemar p and the Holm-adjusted p over the comparisons in the table, since
    several strategies tested against one reference are a family of tests."""
    if reference is not None and reference not in summary:
        raise ValueError(f"reference {reference!r} is not a strategy of the summary {list(summary)}")
    comparisons = comparisons or {}
    best = max((row["success_rate"] for row in summary.values()), default=None)
    lines = [f"### {title}", ""] if title else []
    header = "| strategy | success | rate | 95% CI (Wilson) | mean length | samples/episode |"
    rule = "|---|---|---|---|---|---|"
    holm: dict[str, float] = {}
    if reference is not None:
        header += f" Δ vs {reference} | wins/losses vs {reference} | McNemar p | Holm p |"
        rule += "---|---|---|---|"
        tested = [n for n in summary if n != reference and n in comparisons]
        holm = dict(zip(tested, holm_bonferroni([comparisons[n]["p_value"] for n in tested])))
    lines += [header, rule]
    for name, row in summary.items():
        rate = f"{row['success_rate']:.1%}"
        cells = [
            f"**{name}**" if row["success_rate"] == best else name,
            f"{row['successes']}/{row['episodes']}",
            f"**{rate}**" if row["success_rate"] == best else rate,
            f"[{row['success_low']:.1%}, {row['success_high']:.1%}]",
            f"{row['mean_length']:.1f}",
            f"{row['samples_per_episode']:.1f}",
        ]
        if reference is not None:
            if name == reference:
                cells += ["(reference)", "", "", ""]
            elif name in comparisons:
                cmp = comparisons[name]
                cells += [
                    f"{100 * cmp['difference']:+.1f} pp",
                    f"{cmp['a_only']}/{cmp['b_only']}",
                    _fmt_p(cmp["p_value"]),
                    _fmt_p(holm[name]),
                ]
            else:
                cells += ["—", "—", "—", "—"]
        lines.append("| " + " | ".join(cells) + " |")
    dropped = max((row.get("dropped_pairs", 0) for row in summary.values()), default=0)
    if dropped:
        errors = ", ".join(f"{n}: {row['errors']}" for n, row in summary.items() if row.get("errors"))
        lines += [
            "",
            f"**{dropped} episode pair(s) left out of every row**: their env worker kept dying, so they have "
            f"no outcome (errored episodes per strategy: {errors}).",
        ]
    if reference is not None and holm:
        lines += [
            "",
            f"Paired by initial-state seed. wins/losses: pairs where only this strategy / only {reference} "
            f"succeeded; McNemar: exact two-sided; Holm: adjusted over the {len(holm)} comparisons.",
        ]
    return "\n".join(lines) + "\n"


# Everything at once --------------------------------------------------------------------------------------
def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_evaluation_artifacts(
    out_dir: str | os.PathLike,
    task: str,
    results: Sequence[EpisodeResult],
    records_by_strategy: dict[str, Sequence[ReplanRecord]],
    horizon: int,
    reference: str | None = None,
) -> dict[str, Path]:
    """Write one task's evaluation to `out_dir` and return {artifact: path}.

    Always: episodes.csv, records.csv, success.md (with paired tests when `reference` is given),
    success_bars.png. success_vs_chunk_size.png when the run has fixed / fixed_h<h> strategies.
    heatmap_<strategy>.png for each strategy whose chunk size varies (a fixed h is one flat row, nothing
    to see), and entropy_<strategy>.png for each strategy with AAC entropy records. Everything is
    computed (and unpaired input rejected) before the first file is written."""
    other = sorted({r.task for r in results} - {task})
    if other:
        raise ValueError(f"results hold episodes of other tasks {other}, expected only {task!r}")
    if not results:
        raise ValueError(f"no episode results for task {task!r}")
    summary = summarize(results)
    comparisons: dict[str, dict] | None = None
    if reference is not None:
        if reference not in summary:
            raise ValueError(f"reference {reference!r} has no results; strategies: {list(summary)}")
        ref_rows = [r for r in results if r.strategy == reference]
        comparisons = {
            name: paired_comparison([r for r in results if r.strategy == name], ref_rows)
            for name in summary
            if name != reference
        }
    table = success_table_markdown(summary, reference, comparisons, title=f"{task}: success rate")

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "episodes": write_episodes_csv(results, out / "episodes.csv"),
        "records": write_records_csv(records_by_strategy, task, out / "records.csv"),
    }
    with atomic_path(out / "success.md") as tmp:
        tmp.write_text(table)
    paths["success_table"] = out / "success.md"
    paths["success_bars"] = success_bars(summary, out / "success_bars.png", f"{task}: success rate")
    if any(fixed_chunk_size(name, horizon) is not None for name in summary):
        paths["success_vs_chunk_size"] = success_vs_chunk_size(
            summary, out / "success_vs_chunk_size.png", horizon, f"{task}: success vs fixed chunk size"
        )
    for name, records in records_by_strategy.items():
        if len({r.chunk_size for r in records}) > 1:
            paths[f"heatmap_{name}"] = chunk_size_heatmap(
                records,
                out / f"heatmap_{_slug(name)}.png",
                horizon,
                f"{task} / {name}: distribution of chunk size decisions",
            )
        if any(r.extra.get("entropy") for r in records):
            paths[f"entropy_{name}"] = entropy_curves(
                records, out / f"entropy_{_slug(name)}.png", f"{task} / {name}: action entropy E(t)"
            )
    return paths
