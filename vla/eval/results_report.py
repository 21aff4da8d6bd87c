"""docs/results.md from evaluation records: every number is computed from episodes.csv / records.csv,
so the report can be regenerated and checked (scripts/report.py)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vla.eval.records import read_episodes_csv, read_records_csv
from vla.eval.stats import bootstrap_ci, mcnemar_exact, summarize
from vla.report.figures import chunk_size_heatmap, fixed_chunk_size, success_vs_chunk_size
from vla.types import EpisodeResult
from vla.utils.io import atomic_path


def load_evaluation(root: str | Path) -> tuple[list[EpisodeResult], dict[str, dict[str, list]]]:
    """Every `<task>/episodes.csv` (and records.csv) under `root` (an evaluate.py or rollouts/epoch dir)."""
    root = Path(root)
    episodes = sorted(root.glob("*/episodes.csv"))
    if not episodes:
        raise FileNotFoundError(f"no <task>/episodes.csv under {root}: point at an evaluation directory")
    results, records = [], {}
    for path in episodes:
        results += read_episodes_csv(path)
        rec = path.parent / "records.csv"
        records[path.parent.name] = read_records_csv(rec) if rec.exists() else {}
    return results, records


def _pooled_pairs(results: Sequence[EpisodeResult], a: str, b: str) -> tuple[int, int, int]:
    ra = {(r.task, r.seed): r.success for r in results if r.strategy == a}
    rb = {(r.task, r.seed): r.success for r in results if r.strategy == b}
    keys = sorted(set(ra) & set(rb))
    return len(keys), sum(ra[k] and not rb[k] for k in keys), sum(rb[k] and not ra[k] for k in keys)


def build_report(
    results: Sequence[EpisodeResult],
    records: dict,
    out_dir: str | Path,
    horizon: int = 16,
    command: str = "",
    wall_time: str = "",
) -> str:
    out_dir = Path(out_dir)
    tasks = list(dict.fromkeys(r.task for r in results))
    strategies = list(dict.fromkeys(r.strategy for r in results))
    per_task = {t: summarize([r for r in results if r.task == t]) for t in tasks}
    average = {}
    for s in strategies:
        groups = [[r.success for r in results if r.task == t and r.strategy == s] for t in tasks]
        groups = [g for g in groups if g]
        average[s] = (float(np.mean([np.mean(g) for g in groups])), *bootstrap_ci(groups))
    lines = ["# Results", ""]
    if command:
        lines += ["Reproduce with:", "", f"    {command}", ""]
    if wall_time:
        lines += [f"Wall time of that run: {wall_time}.", ""]
    lines += ["## Success rate (%, Wilson 95% CI per task; stratified bootstrap 95% CI for the average)", ""]
    lines += ["| strategy | " + " | ".join(tasks) + " | average |", "|---" * (len(tasks) + 2) + "|"]
    best = {t: max(per_task[t][s]["success_rate"] for s in per_task[t]) for t in tasks}
    best_avg = max(v[0] for v in average.values())
    for s in strategies:
        cells = []
        for t in tasks:
            row = per_task[t].get(s)
            if row is None:
                cells.append("—")
                continue
            text = f"{100 * row['success_rate']:.1f} [{100 * row['success_low']:.0f}, {100 * row['success_high']:.0f}]"
            cells.append(f"**{text}**" if row["success_rate"] == best[t] else text)
        mean, lo, hi = average[s]
        text = f"{100 * mean:.1f} [{100 * lo:.0f}, {100 * hi:.0f}]"
        cells.append(f"**{text}**" if mean == best_avg else text)
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    n_eps = sorted({per_task[t][s]["episodes"] for t in tasks for s in per_task[t]})
    lines += [
        "",
        f"Episodes per task and strategy: {', '.join(map(str, n_eps))}, paired on initial-state seeds.",
        "",
    ]

    fixed = {s: h for s in strategies if (h := fixed_chunk_size(s, horizon)) is not None}
    if "aac" in strategies and fixed:
        best_fixed = max(fixed, key=lambda s: average[s][0])
        full = next((s for s, h in fixed.items() if h == horizon), None)
        lines += [
            "## AAC against fixed chunk sizes (pooled over tasks, paired)",
            "",
            "| comparison | pairs | AAC only | other only | difference (pp) | exact McNemar p |",
            "|---|---|---|---|---|---|",
        ]
        for label, other in (
            (f"AAC vs best fixed ({best_fixed})", best_fixed),
            (f"AAC vs h = {horizon}", full),
        ):
            if other is None:
                continue
            n, a_only, b_only = _pooled_pairs(results, "aac", other)
            diff = 100 * (a_only - b_only) / n if n else 0.0
            lines.append(
                f"| {label} | {n} | {a_only} | {b_only} | {diff:+.1f} | {mcnemar_exact(a_only, b_only):.3g} |"
            )
        lines.append("")

    lines += [
        "## Inference cost",
        "",
        "| strategy | samples per replan | ms per replan | replans per episode |",
        "|---|---|---|---|",
    ]
    for s in strategies:
        recs = [r for t in tasks for r in records.get(t, {}).get(s, [])]
        eps = [r for r in results if r.strategy == s]
        if recs:
            lines.append(
                f"| {s} | {np.mean([r.num_samples for r in recs]):.1f} | {np.mean([r.ms for r in recs]):.1f} | "
                f"{np.mean([r.num_replans for r in eps]):.1f} |"
            )
    lines.append("")

    figures = out_dir / "results"
    lines += ["## Figures", ""]
    for t in tasks:
        if fixed and any(s in per_task[t] for s in fixed):
            path = success_vs_chunk_size(
                per_task[t], figures / f"success_vs_h_{t}.png", horizon, f"{t}: success vs fixed h"
            )
            lines.append(f"![{t} success vs h](results/{path.name})")
        for s, recs in records.get(t, {}).items():
            if len({r.chunk_size for r in recs}) > 1:
                path = chunk_size_heatmap(
                    recs, figures / f"heatmap_{t}_{s}.png", horizon, f"{t} / {s}: chunk sizes"
                )
                lines.append(f"![{t} {s} heatmap](results/{path.name})")
    lines.append("")
    text = "\n".join(lines)
    with atomic_path(out_dir / "results.md") as tmp:
        tmp.write_text(text)
    return text
