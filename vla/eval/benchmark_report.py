"""results.md of a benchmark run (vla.benchmark): every number is computed from the per-episode and
per-replan CSVs under the run's root, which are copied beside the report so it can be regenerated.

Episodes are paired on (condition, training seed, noise seed, task, initial-state seed): within such a key
every strategy started from the same state with the same perturbation.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vla.eval.artifacts import read_episodes_csv, read_records_csv
from vla.eval.plots import chunk_size_heatmap, fixed_chunk_size, success_vs_chunk_size
from vla.eval.report import summarize
from vla.eval.rollout import EpisodeResult
from vla.eval.stats import (
    cluster_bootstrap_ci,
    holm_bonferroni,
    mcnemar_exact,
    minimum_detectable_difference,
    wilson_interval,
)
from vla.inference.strategies import ReplanRecord
from vla.utils.io import atomic_path

HORIZON = 16


@dataclass(frozen=True)
class Block:
    part: str
    condition: str
    train_seed: int
    noise_seed: int


@dataclass
class Episode:
    block: Block
    result: EpisodeResult

    @property
    def key(self) -> tuple:
        b = self.block
        return (b.condition, b.train_seed, b.noise_seed, self.result.task, self.result.seed)


def load_benchmark(
    root: str | Path,
) -> tuple[list[Episode], dict[tuple[Block, str, str], list[ReplanRecord]]]:
    """Every <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under `root` (records.csv beside it)."""
    root = Path(root)
    files = sorted(root.glob("*/*/seed*/noise*/*/episodes.csv"))
    if not files:
        raise FileNotFoundError(
            f"no <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under {root}: "
            "point at a benchmark root (scripts/benchmark.py writes one)"
        )
    episodes: list[Episode] = []
    records: dict[tuple[Block, str, str], list[ReplanRecord]] = {}
    for path in files:
        task_dir, noise_dir, seed_dir, cond_dir, part_dir = path.parents[0:5]
        block = Block(part_dir.name, cond_dir.name, int(seed_dir.name[4:]), int(noise_dir.name[5:]))
        episodes += [Episode(block, r) for r in read_episodes_csv(path)]
        rec = task_dir / "records.csv"
        if rec.exists():
            for strategy, recs in read_records_csv(rec).items():
                records[(block, task_dir.name, strategy)] = recs
    return episodes, records


def _ordered(values) -> list:
    return list(dict.fromkeys(values))


def _cell(rows: Sequence[Episode]) -> str:
    wins, n = sum(e.result.success for e in rows), len(rows)
    low, high = wilson_interval(wins, n)
    return f"{100 * wins / n:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


class BenchmarkReport:
    def __init__(self, episodes: Sequence[Episode], records: dict, out_dir: str | Path) -> None:
        self.episodes, self.records, self.out_dir = list(episodes), records, Path(out_dir)
        self.figures = self.out_dir / "figures"
        self.by = defaultdict(list)  # (part, condition, task, strategy) -> episodes
        for e in self.episodes:
            self.by[(e.block.part, e.block.condition, e.result.task, e.result.strategy)].append(e)
        self.family: list[tuple[str, float]] = []  # (placeholder, p) of every test, Holm-adjusted at the end

    # selections -------------------------------------------------------------------------------------
    def parts(self) -> list[str]:
        """The widest parts (most tasks) first: the main table leads."""
        names = _ordered(e.block.part for e in self.episodes)
        width = {p: len({e.result.task for e in self.episodes if e.block.part == p}) for p in names}
        return sorted(names, key=lambda p: (-width[p], p))

    def conditions(self, part: str) -> list[str]:
        return _ordered(e.block.condition for e in self.episodes if e.block.part == part)

    def tasks(self, part: str, condition: str) -> list[str]:
        return _ordered(
            e.result.task for e in self.episodes if e.block.part == part and e.block.condition == condition
        )

    def strategies(self, part: str) -> list[str]:
        return _ordered(e.result.strategy for e in self.episodes if e.block.part == part)

    def blocks(self, rows: Sequence[Episode]) -> list[list[float]]:
        grouped = defaultdict(list)
        for e in rows:
            grouped[(e.block.train_seed, e.block.noise_seed)].append(float(e.result.success))
        return [grouped[k] for k in sorted(grouped)]

    def average(self, part: str, condition: str, strategy: str) -> tuple[float, float, float] | None:
        """Task-averaged success with its seed-block bootstrap interval."""
        tasks = [t for t in self.tasks(part, condition) if self.by[(part, condition, t, strategy)]]
        if not tasks:
            return None
        rows = [self.by[(part, condition, t, strategy)] for t in tasks]
        mean = float(np.mean([np.mean([e.result.success for e in r]) for r in rows]))
        low, high = cluster_bootstrap_ci([self.blocks(r) for r in rows])
        return mean, low, high

    def pairs(self, part: str, condition: str, a: str, b: str, tasks: Sequence[str] | None = None) -> dict:
        """Paired outcomes of strategies a and b, pooled over tasks: counts, difference, intervals, p."""
        tasks = tasks or self.tasks(part, condition)
        diffs_by_task, n, a_only, b_only = [], 0, 0, 0
        for t in tasks:
            ra = {e.key: e for e in self.by[(part, condition, t, a)]}
            rb = {e.key: e for e in self.by[(part, condition, t, b)]}
            keys = sorted(set(ra) & set(rb))
            if not keys:
                continue
            grouped = defaultdict(list)
            for k in keys:
                d = float(ra[k].result.success) - float(rb[k].result.success)
                grouped[(k[1], k[2])].append(d)
                a_only += d > 0
                b_only += d < 0
            n += len(keys)
            diffs_by_task.append([grouped[g] for g in sorted(grouped)])
        if not n:
            return {"n": 0}
        mean = float(np.mean([np.mean(np.concatenate(blocks)) for blocks in diffs_by_task]))
        low, high = cluster_bootstrap_ci(diffs_by_task)
        return {
            "n": n,
            "a_only": a_only,
            "b_only": b_only,
            "difference": mean,
            "low": low,
            "high": high,
            "p": mcnemar_exact(a_only, b_only),
            # at the observed discordant rate; undefined when the two never disagreed
            "mdd": minimum_detectable_difference(n, (a_only + b_only) / n) if a_only + b_only else None,
        }

    # sections ---------------------------------------------------------------------------------------
    def success_table(self, part: str, condition: str) -> list[str]:
        tasks, strategies = self.tasks(part, condition), self.strategies(part)
        rates = {
            (t, s): np.mean([e.result.success for e in self.by[(part, condition, t, s)]])
            for t in tasks
            for s in strategies
            if self.by[(part, condition, t, s)]
        }
        averages = {s: a for s in strategies if (a := self.average(part, condition, s)) is not None}
        best = {t: max(v for (tt, _), v in rates.items() if tt == t) for t in tasks}
        best_avg = max(v[0] for v in averages.values())
        lines = ["| strategy | " + " | ".join(tasks) + " | average |", "|---" * (len(tasks) + 2) + "|"]
        for s in strategies:
            cells = []
            for t in tasks:
                rows = self.by[(part, condition, t, s)]
                text = _cell(rows) if rows else "—"
                cells.append(f"**{text}**" if rows and rates[(t, s)] == best[t] else text)
            if s in averages:
                mean, low, high = averages[s]
                text = f"{100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}]"
                cells.append(f"**{text}**" if mean == best_avg else text)
            else:
                cells.append("—")
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
        n = sorted({len(self.by[(part, condition, t, s)]) for t in tasks for s in strategies} - {0})
        saturated = [t for t in tasks if all(v >= 0.95 for (tt, _), v in rates.items() if tt == t)] + [
            t for t in tasks if all(v <= 0.05 for (tt, _), v in rates.items() if tt == t)
        ]
        lines += ["", f"Paired episodes per cell: {', '.join(map(str, n))}."]
        if saturated:
            lines.append(f"Saturated (every strategy >= 95% or <= 5%): {', '.join(saturated)}.")
        return [*lines, ""]

    def fixed_strategies(self, part: str) -> dict[str, int]:
        return {s: h for s in self.strategies(part) if (h := fixed_chunk_size(s, HORIZON)) is not None}

    def comparison_rows(self, part: str, condition: str, reference: str, others: Sequence[str]) -> list[str]:
        lines = []
        for other in others:
            c = self.pairs(part, condition, reference, other)
            if not c["n"]:
                continue
            token = f"@@holm{len(self.family)}@@"
            self.family.append((token, c["p"]))
            mdd = "—" if c["mdd"] is None else f"{100 * c['mdd']:.1f}"
            lines.append(
                f"| {condition} | {reference} vs {other} | {c['n']} | {c['a_only']} | {c['b_only']} | "
                f"{100 * c['difference']:+.1f} [{100 * c['low']:+.1f}, {100 * c['high']:+.1f}] | "
                f"{c['p']:.3g} | {token} | {mdd} |"
            )
        return lines

    def aac_comparisons(self, part: str) -> list[str]:
        lines = [
            "| condition | comparison | pairs | first only | second only | difference, pp [95% CI] "
            "| exact McNemar p | Holm p | MDD (pp) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        fixed = self.fixed_strategies(part)
        for condition in self.conditions(part):
            avg = {s: a[0] for s in fixed if (a := self.average(part, condition, s)) is not None}
            if "aac" not in self.strategies(part) or not avg:
                continue
            best = max(avg, key=avg.get)
            full = next((s for s, h in fixed.items() if h == HORIZON), None)
            others = [best] + [s for s in [full] if s and s != best]
            others += [s for s in self.strategies(part) if s not in (*others, "aac")]
            lines += self.comparison_rows(part, condition, "aac", others)
            self._best_fixed[(part, condition)] = best
            self._verdicts.append(self.verdict(part, condition, best))
        return [*lines, ""]

    def verdict(self, part: str, condition: str, best: str) -> str:
        """One sentence, from the numbers: did AAC beat the best fixed h, relative to the interval?"""
        c = self.pairs(part, condition, "aac", best)
        diff, low, high = (100 * c[k] for k in ("difference", "low", "high"))
        if low > 0:
            outcome = "AAC beat it: the interval lies above 0"
        elif high < 0:
            outcome = "AAC lost to it: the interval lies below 0"
        else:
            outcome = "no difference is resolved: the interval contains 0"
        return (
            f"- `{condition}` ({part}, {c['n']} pairs): AAC minus the best fixed h ({best}) = {diff:+.1f} pp, "
            f"95% CI [{low:+.1f}, {high:+.1f}], exact McNemar p = {c['p']:.3g}; {outcome}"
            + ("." if c["mdd"] is None else f" (the design detects about {100 * c['mdd']:.0f} pp here).")
        )

    def aac_terms(self) -> list[str]:
        """Which term set AAC's h*: the entropy rule (h_entropy) or the motion bound (xi)."""
        lines = [
            "| part | condition | task | strategy | replans | mean h* | mean h_entropy | mean xi "
            "| h* set by xi | by entropy |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        grouped = defaultdict(list)
        for (block, task, strategy), recs in self.records.items():
            if recs and "bound" in recs[0].extra:
                grouped[(block.part, block.condition, task, strategy)] += recs
        for (part, condition, task, strategy), recs in grouped.items():
            xi = np.mean([r.extra["bound"] == "xi" for r in recs])
            lines.append(
                f"| {part} | {condition} | {task} | {strategy} | {len(recs)} | "
                f"{np.mean([r.chunk_size for r in recs]):.1f} | "
                f"{np.mean([r.extra['h_entropy'] for r in recs]):.1f} | "
                f"{np.mean([r.extra['xi'] for r in recs]):.1f} | {100 * xi:.0f}% | {100 * (1 - xi):.0f}% |"
            )
        return [*lines, ""]

    def cost_table(self, part: str) -> list[str]:
        lines = [
            "| strategy | samples per replan | ms per replan (mean / median) | replans per episode "
            "| samples per episode | mean executed chunk |",
            "|---|---|---|---|---|---|",
        ]
        for s in self.strategies(part):
            recs = [
                r for (b, _, name), rr in self.records.items() if b.part == part and name == s for r in rr
            ]
            eps = [e.result for e in self.episodes if e.block.part == part and e.result.strategy == s]
            if not recs:
                continue
            ms = [r.ms for r in recs]
            lines.append(
                f"| {s} | {np.mean([r.num_samples for r in recs]):.1f} | {np.mean(ms):.1f} / {np.median(ms):.1f} | "
                f"{np.mean([r.num_replans for r in eps]):.1f} | {np.mean([r.num_samples for r in eps]):.1f} | "
                f"{np.mean([r.chunk_size for r in recs]):.1f} |"
            )
        return [*lines, ""]

    def equal_compute(self, part: str) -> list[str]:
        """Success against samples drawn per episode: what each strategy bought with its inference budget."""
        lines = [
            "| condition | strategy | samples per episode | task-averaged success [95% CI] |",
            "|---|---|---|---|",
        ]
        for condition in self.conditions(part):
            rows = []
            for s in self.strategies(part):
                eps = [
                    e.result for t in self.tasks(part, condition) for e in self.by[(part, condition, t, s)]
                ]
                avg = self.average(part, condition, s)
                if eps and avg:
                    rows.append((np.mean([r.num_samples for r in eps]), s, avg))
            for samples, s, (mean, low, high) in sorted(rows):
                lines.append(
                    f"| {condition} | {s} | {samples:.0f} | {100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] |"
                )
        return [*lines, ""]

    def seed_spread(self, part: str) -> list[str]:
        """Success per (training seed, noise seed) block, pooled over tasks: how much the seeds alone move it."""
        blocks = sorted(
            {(e.block.train_seed, e.block.noise_seed) for e in self.episodes if e.block.part == part}
        )
        header = " | ".join(f"T{t}/N{n}" for t, n in blocks)
        lines = [
            f"| condition | strategy | {header} | max - min (pp) |",
            "|---" * (len(blocks) + 3) + "|",
        ]
        for condition in self.conditions(part):
            for s in self.strategies(part):
                rates = []
                for t, n in blocks:
                    rows = [
                        e.result.success
                        for task in self.tasks(part, condition)
                        for e in self.by[(part, condition, task, s)]
                        if (e.block.train_seed, e.block.noise_seed) == (t, n)
                    ]
                    rates.append(100 * np.mean(rows) if rows else float("nan"))
                cells = " | ".join("—" if np.isnan(r) else f"{r:.0f}" for r in rates)
                spread = np.nanmax(rates) - np.nanmin(rates)
                lines.append(f"| {condition} | {s} | {cells} | {spread:.0f} |")
        return [*lines, ""]

    def ablation_table(self, part: str, names: Sequence[str]) -> list[str]:
        """Success and cost of AAC variants on the ablation's blocks; a variant the ablation did not run
        (the main grid's `aac`: N = 20, alpha = 3) is read from the part that has it, on the same blocks."""
        lines = []
        blocks = {(e.block.train_seed, e.block.noise_seed) for e in self.episodes if e.block.part == part}
        for condition in self.conditions(part):
            tasks = self.tasks(part, condition)
            lines += [
                f"Condition `{condition}`, blocks {sorted(blocks)} (training seed, noise seed):",
                "",
                "| variant | "
                + " | ".join(tasks)
                + " | average [95% CI] | ms per replan | samples per episode "
                "| mean h* | h* set by xi |",
                "|---" * (len(tasks) + 6) + "|",
            ]
            for name in names:
                src = next(
                    (
                        q
                        for q in [part, *self.parts()]
                        if any(self.by[(q, condition, t, name)] for t in tasks)
                    ),
                    None,
                )
                if src is None:
                    continue
                rows = {
                    t: [
                        e
                        for e in self.by[(src, condition, t, name)]
                        if (e.block.train_seed, e.block.noise_seed) in blocks
                    ]
                    for t in tasks
                }
                cells = [_cell(r) if r else "—" for r in rows.values()]
                present = [r for r in rows.values() if r]
                mean = float(np.mean([np.mean([e.result.success for e in r]) for r in present]))
                low, high = cluster_bootstrap_ci([self.blocks(r) for r in present])
                recs = [
                    r
                    for (b, task, s), rr in self.records.items()
                    if (b.part, b.condition, s) == (src, condition, name)
                    and task in tasks
                    and (b.train_seed, b.noise_seed) in blocks
                    for r in rr
                ]
                samples = np.mean([e.result.num_samples for r in present for e in r])
                if recs:
                    xi = np.mean([r.extra.get("bound") == "xi" for r in recs])
                    cost = (
                        f"{np.mean([r.ms for r in recs]):.1f} | {samples:.0f} | "
                        f"{np.mean([r.chunk_size for r in recs]):.1f} | {100 * xi:.0f}%"
                    )
                else:
                    cost = f"— | {samples:.0f} | — | —"
                label = name if src == part else f"{name} (from part `{src}`)"
                lines.append(
                    f"| {label} | "
                    + " | ".join(cells)
                    + f" | {100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] | {cost} |"
                )
            lines.append("")
        return lines

    def figures_for(self, part: str) -> list[str]:
        lines = []
        fixed = self.fixed_strategies(part)
        for condition in self.conditions(part):
            for t in self.tasks(part, condition):
                summary = summarize(
                    [e.result for s in self.strategies(part) for e in self.by[(part, condition, t, s)]]
                )
                if fixed and any(s in summary for s in fixed):
                    path = success_vs_chunk_size(
                        summary,
                        self.figures / f"success_vs_h_{part}_{condition}_{t}.png",
                        HORIZON,
                        f"{t} ({condition}): success vs fixed h",
                    )
                    lines.append(f"![{t} {condition} success vs h](figures/{path.name})")
        for (part_name, condition, task, strategy), recs in self._variable_records(part).items():
            path = chunk_size_heatmap(
                recs,
                self.figures / f"heatmap_{part_name}_{condition}_{task}_{strategy}.png",
                HORIZON,
                f"{task} ({condition}) / {strategy}: chunk sizes over the episode",
            )
            lines.append(f"![{task} {condition} {strategy} heatmap](figures/{path.name})")
        return [*lines, ""]

    def _variable_records(self, part: str) -> dict:
        grouped = defaultdict(list)
        for (block, task, strategy), recs in self.records.items():
            if block.part == part:
                grouped[(block.part, block.condition, task, strategy)] += recs
        return {
            k: v for k, v in grouped.items() if len({r.chunk_size for r in v}) > 1 and k[3].startswith("aac")
        }

    # the whole report -------------------------------------------------------------------------------
    def build(self, header: Sequence[str] = (), performance: Sequence[str] = ()) -> str:
        self._lines: list[str] = ["# Results", "", *header]
        self._best_fixed: dict = {}
        main_parts = [p for p in self.parts() if "aac" in self.strategies(p)]
        ablation_parts = [p for p in self.parts() if p not in main_parts]
        for part in main_parts:
            for condition in self.conditions(part):
                self._lines += [
                    f"## Success rate: `{condition}` (part `{part}`)",
                    "",
                    "%, Wilson 95% interval per cell; the average over tasks with a 95% bootstrap interval "
                    "that resamples seed blocks (training seed x noise seed) and episodes within them. "
                    "Best per column in bold.",
                    "",
                ]
                self._lines += self.success_table(part, condition)
        self._lines += [
            "## Paired comparisons: AAC against every other strategy (pooled over tasks)",
            "",
            "First the best fixed h of that condition (chosen on these same episodes, which favours it), then "
            "h = 16, then the rest. Difference = first minus second, task-averaged, with a seed-block bootstrap "
            "interval. Holm's correction runs over every test in this table. MDD: the smallest difference "
            "this many pairs detects (alpha 0.05, power 0.8) at the observed discordant rate.",
            "",
        ]
        self._verdicts: list[str] = []
        for part in main_parts:
            self._lines += self.aac_comparisons(part)
        self._apply_holm()
        if self._verdicts:
            self._lines += ["Verdict, computed from the rows above:", "", *self._verdicts, ""]
        for part in main_parts:
            self._lines += [f"## Success at equal compute (part `{part}`)", ""]
            self._lines += self.equal_compute(part)
            self._lines += [
                f"## Seed blocks (part `{part}`): task-pooled success per training seed T and noise seed N",
                "",
            ]
            self._lines += self.seed_spread(part)
        self._lines += ["## Which term set AAC's chunk size", ""]
        self._lines += self.aac_terms()
        for part in ablation_parts:
            names = self.strategies(part)
            by_n = ["aac_n1", "aac_n5", "aac_n10", "aac", "aac_n40"]
            by_alpha = ["aac_alpha1p5", "aac", "aac_alpha6", "aac_alpha_auto"]
            self._lines += [f"## Ablation: number of samples N (part `{part}`)", ""]
            self._lines += self.ablation_table(part, [n for n in by_n if n in names or n == "aac"])
            self._lines += [f"## Ablation: alpha (part `{part}`)", ""]
            self._lines += self.ablation_table(part, [n for n in by_alpha if n in names or n == "aac"])
        for part in self.parts():
            self._lines += [f"## Inference cost (part `{part}`, measured inside the rollouts)", ""]
            self._lines += self.cost_table(part)
        self._lines += [*performance]
        self._lines += ["## Figures", ""]
        for part in main_parts:
            self._lines += self.figures_for(part)
        return "\n".join(self._lines) + "\n"

    def _apply_holm(self) -> None:
        if not self.family:
            return
        adjusted = holm_bonferroni([p for _, p in self.family])
        tokens = dict(zip((t for t, _ in self.family), adjusted, strict=True))
        self._lines = [
            next((line.replace(t, f"{p:.3g}") for t, p in tokens.items() if t in line), line)
            for line in self._lines
        ]
        self.family = []


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import torch

    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return (
        f"{cpu}, {os.cpu_count()} cores, {gpu}; torch {torch.__version__}, Python {platform.python_version()}"
    )


def performance_section(perf_dir: str | Path) -> list[str]:
    """The perf/*.json the benchmark measured (scripts/bench_*.py), as tables."""
    perf_dir = Path(perf_dir)
    if not perf_dir.is_dir():
        return []
    lines = ["## Performance", ""]
    machine = perf_dir / "machine.txt"
    if machine.exists():
        lines += [
            f"Measured on: {machine.read_text().strip()}, after the rollouts, one benchmark at a time.",
            "",
        ]
    envs = perf_dir / "bench_envs.json"
    if envs.exists():
        data = json.loads(envs.read_text())
        lines += [
            f"Env steps per second ({data['task']}, random actions):",
            "",
            "| setting | steps/s |",
            "|---|---|",
        ]
        for row in data["rows"]:
            name = row.get("setting") or ", ".join(f"{k}={v}" for k, v in row.items() if k != "steps_per_s")
            lines.append(f"| {name} | {row.get('steps_per_s', float('nan')):.1f} |")
        lines.append("")
    train = perf_dir / "bench_train.json"
    if train.exists():
        data = json.loads(train.read_text())
        lines += ["Training throughput (scripts/bench_train.py):", "", "| measure | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in data.items()]
        lines.append("")
    inference = perf_dir / "bench_inference.json"
    if inference.exists():
        data = json.loads(inference.read_text())
        lines += [
            f"ms per replan of the benchmark policy against N (device {data['device']}, batch of one env):",
            "",
            "| N | " + " | ".join(map(str, data["samples"])) + " |",
            "|---" * (len(data["samples"]) + 1) + "|",
            "| ms | " + " | ".join(f"{t:.2f}" for t in data["ms_per_replan"]) + " |",
            "",
        ]
    return lines


def copy_records(root: str | Path, out_dir: str | Path) -> Path:
    """The CSVs the report reads, copied under <out_dir>/records with the same layout (so it can be rebuilt)."""
    root, dest = Path(root), Path(out_dir) / "records"
    for path in sorted(root.glob("*/*/seed*/noise*/*/*.csv")):
        if path.name not in ("episodes.csv", "records.csv"):
            continue
        target = dest / path.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
    return dest


def write_report(root: str | Path, out_dir: str | Path, header: Sequence[str] = (), copy: bool = True) -> str:
    """results.md (and figures/, records/) in `out_dir` from the benchmark under `root`."""
    root, out_dir = Path(root), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    source = (
        copy_records(root, out_dir) if copy and root.resolve() != (out_dir / "records").resolve() else root
    )
    episodes, records = load_benchmark(source)
    perf = performance_section(root / "perf") or performance_section(out_dir / "perf")
    if copy and (root / "perf").is_dir() and root.resolve() != out_dir.resolve():
        shutil.copytree(root / "perf", out_dir / "perf", dirs_exist_ok=True)
    text = BenchmarkReport(episodes, records, out_dir).build(header, perf)
    with atomic_path(out_dir / "results.md") as tmp:
        tmp.write_text(text)
    return text


def grid_description(bench, full_grid: str | Path | None = None) -> list[str]:
    """What this run evaluated, and (against the full grid's config) what it left out."""
    lines = [
        "## The grid",
        "",
        "| part | strategies | tasks | conditions | training seeds | noise seeds | episodes per cell |",
    ]
    lines.append("|---|---|---|---|---|---|---|")
    for name, p in bench.parts.items():
        cell = len(p.train_seeds) * len(p.noise_seeds) * p.episodes
        lines.append(
            f"| {name} | {', '.join(p.strategies)} | {', '.join(p.tasks)} | {', '.join(p.conditions)} | "
            f"{', '.join(map(str, p.train_seeds))} | {', '.join(map(str, p.noise_seeds))} | "
            f"{cell} ({len(p.train_seeds)} x {len(p.noise_seeds)} blocks x {p.episodes}) |"
        )
    lines.append("")
    if full_grid is None or not Path(full_grid).exists():
        return lines
    from omegaconf import OmegaConf

    full = OmegaConf.to_container(OmegaConf.load(full_grid), resolve=False)["parts"]
    ran = bench.parts.values()
    left = []
    for name, p in full.items():
        for condition in p["conditions"]:
            for task in p["tasks"]:
                covering = [q for q in ran if condition in q.conditions and task in q.tasks]
                groups = {g for q in covering for g in q.strategies}
                missing = [g for g in p["strategies"] if g not in groups]
                if not covering:
                    left.append(f"{name}: {task} under `{condition}` (all strategies)")
                elif missing:
                    left.append(f"{name}: {task} under `{condition}`: strategy groups {', '.join(missing)}")
        target = len(p["train_seeds"]) * len(p["noise_seeds"]) * p["episodes"]
        sizes = sorted({len(q.train_seeds) * len(q.noise_seeds) * q.episodes for q in ran})
        if sizes and max(sizes) < target:
            left.append(
                f"{name}: {target} episodes per cell in the full grid, {', '.join(map(str, sizes))} here"
            )
    if left:
        lines += [f"Left out, against the full grid ({Path(full_grid).name}):", ""]
        lines += [f"- {item}" for item in left] + [""]
    return lines
