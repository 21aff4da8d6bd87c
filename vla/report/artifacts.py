"""What an evaluation leaves on disk: its records (vla.eval.records), a markdown success table with paired
tests, and the figures. Every file is written to a temporary sibling and renamed (`atomic_path`)."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

from vla.eval.records import write_episodes_csv, write_records_csv
from vla.report.figures import (
    chunk_size_heatmap,
    entropy_curves,
    fixed_chunk_sizes,
    success_bars,
    success_vs_chunk_size,
)
from vla.report.tables import success_table_markdown
from vla.types import TaskEvaluation
from vla.utils.io import OutputExistsError, atomic_path

# what write_evaluation_artifacts writes into a task's folder (and what a killed atomic_path leaves there)
ARTIFACT_NAME = re.compile(
    r"(episodes|records)\.csv|success\.md|(success_bars|success_vs_chunk_size|(heatmap|entropy)_[\w.-]+)\.png"
    r"|\..+\.tmp-[0-9]+"
)


def check_artifact_dir(out: Path) -> None:
    """A task's artifact folder is new, or a folder of earlier artifacts: never a link (writes would land
    wherever it leads), a file, or a folder of someone's files that episodes.csv would be put among."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise OutputExistsError(
            f"{out} is a {'link' if out.is_symlink() else 'file'}, not a folder of evaluation artifacts: "
            "refusing to write into it; choose another output folder, or move it away"
        )
    foreign = sorted(n for n in os.listdir(out) if not ARTIFACT_NAME.fullmatch(n)) if out.is_dir() else []
    if foreign:
        raise OutputExistsError(
            f"{out} holds {', '.join(foreign[:5])}{' and more' if len(foreign) > 5 else ''}, which are not "
            "evaluation artifacts: refusing to write episodes.csv and the rest beside them; choose another "
            "output folder, or move them away"
        )


# Everything at once --------------------------------------------------------------------------------------
def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def write_evaluation_artifacts(
    out_dir: str | os.PathLike, ev: TaskEvaluation, horizon: int, strategies: Mapping[str, Mapping]
) -> dict[str, Path]:
    """Write one task's evaluation to `out_dir` and return {artifact: path}.

    Always: episodes.csv, records.csv, success.md (with the paired tests against the reference),
    success_bars.png. success_vs_chunk_size.png when the run has fixed / fixed_h<h> strategies.
    heatmap_<strategy>.png for each strategy whose chunk size varies (a fixed h is one flat row, nothing
    to see), and entropy_<strategy>.png for each strategy with AAC entropy records. `strategies`: each
    strategy's `describe()`, which says which ones are fixed (and their h)."""
    task, results, records_by_strategy, summary = ev.task, ev.results, ev.records, ev.summary
    other = sorted({r.task for r in results} - {task})
    if other:
        raise ValueError(f"results hold episodes of other tasks {other}, expected only {task!r}")
    if not results:
        raise ValueError(f"no episode results for task {task!r}")
    table = success_table_markdown(summary, ev.reference, ev.comparisons, title=f"{task}: success rate")

    out = Path(out_dir)
    check_artifact_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "episodes": write_episodes_csv(results, out / "episodes.csv"),
        "records": write_records_csv(records_by_strategy, task, out / "records.csv"),
    }
    with atomic_path(out / "success.md") as tmp:
        tmp.write_text(table)
    paths["success_table"] = out / "success.md"
    paths["success_bars"] = success_bars(summary, out / "success_bars.png", f"{task}: success rate")
    fixed = {n: h for n, h in fixed_chunk_sizes(strategies).items() if n in summary}
    if fixed:
        paths["success_vs_chunk_size"] = success_vs_chunk_size(
            summary, out / "success_vs_chunk_size.png", fixed, f"{task}: success vs fixed chunk size"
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
