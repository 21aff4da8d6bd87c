"""results.md of a benchmark run (vla.benchmark): every number is computed from the per-episode and
per-replan CSVs under the run's root, which are copied beside the report so it can be regenerated.

Episodes are paired on (condition, training seed, noise seed, task, initial-state seed): within such a key
every strategy started from the same state with the same perturbation.
"""

from __future__ import annotations

import gzip
import json
import os
import platform
import shutil
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vla.eval.records import read_episodes_csv, read_records_csv
from vla.eval.stats import (
    cluster_bootstrap_ci,
    holm_bonferroni,
    mcnemar_exact,
    minimum_detectable_difference,
    summarize,
    wilson_interval,
)
from vla.report.figures import chunk_size_heatmap, fixed_chunk_size, success_vs_chunk_size
from vla.types import EpisodeResult, ReplanRecord
from vla.utils.io import atomic_path

HORIZON = 16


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


def load_benchmark(
    root: str | Path, parts: Sequence[str] | None = None
) -> tuple[list[Episode], dict[tuple[Block, str, str], list[ReplanRecord]]]:
    """Every <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under `root` (records.csv beside it),
    of the named parts only when `parts` is given (default: those of <root>/grid.json, if any). An episode
    found twice (two parts covering one block) is an error: it would be counted twice."""
    root = Path(root)
    if parts is None and (root / "grid.json").exists():
        parts = list(json.loads((root / "grid.json").read_text())["parts"])
    files = sorted(root.glob("*/*/seed*/noise*/*/episodes.csv*"))
    if parts is not None:
        files = [f for f in files if f.relative_to(root).parts[0] in parts]
    if not files:
        raise FileNotFoundError(
            f"no <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv under {root}: "
            "point at a benchmark root (scripts/benchmark.py writes one)"
        )
    episodes: list[Episode] = []
    records: dict[tuple[Block, str, str], list[ReplanRecord]] = {}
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


def _ordered(values) -> list:
    return list(dict.fromkeys(values))


def _cell(rows: Sequence[Episode]) -> str:
    wins, n = sum(e.result.success for e in rows), len(rows)
    low, high = wilson_interval(wins, n)
    return f"{100 * wins / n:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def bound_shares(records: Sequence[ReplanRecord]) -> tuple[float, float, float]:
    """Fractions of AAC replans whose h* the motion bound set alone (xi > h_entropy), the entropy elbow set
    alone (h_entropy > xi), and both (equal)."""
    xi = np.array([r.extra["xi"] for r in records])
    he = np.array([r.extra["h_entropy"] for r in records])
    return float(np.mean(xi > he)), float(np.mean(he > xi)), float(np.mean(xi == he))


def is_ablation(strategy: str) -> bool:
    """AAC variants of the ablations (aac_n5, aac_alpha6, ...): tabled apart from the main comparison."""
    return strategy.startswith("aac_")


class BenchmarkReport:
    """Tables and figures per condition, pooling every part of the grid that ran that condition (parts only
    split the work: a (condition, training seed, noise seed) block is evaluated in exactly one part)."""

    def __init__(self, episodes: Sequence[Episode], records: dict, out_dir: str | Path) -> None:
        self.episodes, self.out_dir = list(episodes), Path(out_dir)
        self.figures = self.out_dir / "figures"
        self.by = defaultdict(list)  # (condition, task, strategy) -> episodes
        for e in self.episodes:
            self.by[(e.block.condition, e.result.task, e.result.strategy)].append(e)
        self.records = defaultdict(list)  # (condition, task, strategy) -> [(block, record)]
        for (block, task, strategy), recs in records.items():
            self.records[(block.condition, task, strategy)] += [(block, r) for r in recs]
        self.family: list[tuple[str, float]] = []  # (placeholder, p) of every test, Holm-adjusted at the end

    # selections -------------------------------------------------------------------------------------
    def conditions(self) -> list[str]:
        order = {"nominal": 0}
        found = _ordered(e.block.condition for e in self.episodes)
        return sorted(found, key=lambda c: (order.get(c, 1), found.index(c)))

    def tasks(self, condition: str) -> list[str]:
        """Tasks of a condition, the most-evaluated first."""
        count = defaultdict(int)
        for e in self.episodes:
            if e.block.condition == condition and not is_ablation(e.result.strategy):
                count[e.result.task] += 1
        return sorted(count, key=lambda t: -count[t])

    def strategies(self, ablation: bool = False) -> list[str]:
        return [s for s in _ordered(e.result.strategy for e in self.episodes) if is_ablation(s) == ablation]

    def fixed_strategies(self) -> dict[str, int]:
        return {s: h for s in self.strategies() if (h := fixed_chunk_size(s, HORIZON)) is not None}

    @staticmethod
    def blocks(rows: Sequence[Episode]) -> list[list[float]]:
        grouped = defaultdict(list)
        for e in rows:
            grouped[e.block.seeds].append(float(e.result.success))
        return [grouped[k] for k in sorted(grouped)]

    def cell_sizes(self) -> dict[tuple[str, str], int]:
        """(condition, task) -> the fewest episodes any main strategy has there (what the run delivered)."""
        out: dict[tuple[str, str], int] = {}
        for (condition, task, strategy), rows in self.by.items():
            if not is_ablation(strategy):
                out[(condition, task)] = min(out.get((condition, task), len(rows)), len(rows))
        return out

    def rate(self, condition: str, task: str, strategy: str) -> float | None:
        rows = self.by[(condition, task, strategy)]
        return float(np.mean([e.result.success for e in rows])) if rows else None

    SATURATION = 0.10  # a task is compared unless every strategy is below 10% or every one above 90%

    def compared_tasks(self, condition: str) -> list[str]:
        """Tasks whose success is not saturated (SATURATION): where a comparison is made."""
        out, edge = [], self.SATURATION
        for t in self.tasks(condition):
            rates = [r for s in self.strategies() if (r := self.rate(condition, t, s)) is not None]
            if rates and not (all(r < edge for r in rates) or all(r > 1 - edge for r in rates)):
                out.append(t)
        return out

    def average(
        self, condition: str, strategy: str, tasks: Sequence[str] | None = None, blocks=None
    ) -> tuple[float, float, float] | None:
        """Task-averaged success with its seed-block bootstrap interval (optionally on some blocks only)."""
        rows = []
        for t in tasks or self.tasks(condition):
            r = [e for e in self.by[(condition, t, strategy)] if blocks is None or e.block.seeds in blocks]
            if r:
                rows.append(r)
        if not rows:
            return None
        mean = self._task_mean(rows)
        keys = [sorted({e.block.seeds for e in r}) for r in rows]
        shared = all(k == keys[0] for k in keys)
        low, high = cluster_bootstrap_ci([self.blocks(r) for r in rows], shared_blocks=shared)
        return mean, low, high

    @staticmethod
    def _task_mean(rows_by_task: Sequence[Sequence[Episode]]) -> float:
        return float(np.mean([np.mean([e.result.success for e in r]) for r in rows_by_task]))

    def pairs(self, condition: str, a: str, b: str, tasks: Sequence[str] | None = None) -> dict:
        """Paired outcomes of strategies a and b, pooled over tasks: counts, difference, intervals, p."""
        diffs_by_task, block_keys, n, a_only, b_only = [], [], 0, 0, 0
        for t in tasks or self.tasks(condition):
            ra = {e.key: e for e in self.by[(condition, t, a)]}
            rb = {e.key: e for e in self.by[(condition, t, b)]}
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
            block_keys.append(sorted(grouped))
        if not n:
            return {"n": 0}
        mean = float(np.mean([np.mean(np.concatenate(blocks)) for blocks in diffs_by_task]))
        shared = all(k == block_keys[0] for k in block_keys)
        low, high = cluster_bootstrap_ci(diffs_by_task, shared_blocks=shared)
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
    def success_table(self, condition: str) -> list[str]:
        tasks, strategies = self.tasks(condition), self.strategies()
        compared = self.compared_tasks(condition)
        averages = {
            s: a for s in strategies if (a := self.average(condition, s, compared or tasks)) is not None
        }
        best = {
            t: max((r for s in strategies if (r := self.rate(condition, t, s)) is not None), default=None)
            for t in tasks
        }
        best_avg = max(v[0] for v in averages.values()) if averages else None
        heads = []
        for t in tasks:
            counts = sorted({len(self.by[(condition, t, s)]) for s in strategies} - {0})
            n = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
            heads.append(f"{t} (n = {n})")
        avg_head = "average of " + (", ".join(compared) if compared and compared != tasks else "all tasks")
        lines = ["| strategy | " + " | ".join(heads) + f" | {avg_head} |", "|---" * (len(tasks) + 2) + "|"]
        for s in strategies:
            cells = []
            for t in tasks:
                rows = self.by[(condition, t, s)]
                text = _cell(rows) if rows else "—"
                cells.append(f"**{text}**" if rows and self.rate(condition, t, s) == best[t] else text)
            if s in averages:
                mean, low, high = averages[s]
                text = f"{100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}]"
                cells.append(f"**{text}**" if mean == best_avg else text)
            else:
                cells.append("—")
            lines.append(f"| {s} | " + " | ".join(cells) + " |")
        saturated = [t for t in tasks if t not in compared]
        lines.append("")
        if saturated:
            lines.append(
                f"Saturated (every strategy below {100 * self.SATURATION:.0f}% or every one above "
                f"{100 - 100 * self.SATURATION:.0f}%): {', '.join(saturated)}; no comparison is made there."
            )
        return [*lines, ""]

    def comparison_rows(
        self, condition: str, reference: str, others: Sequence[str]
    ) -> tuple[list[str], dict[str, dict]]:
        """Table rows of `reference` against each of `others`, and the paired comparisons behind them."""
        lines, computed = [], {}
        tasks = self.compared_tasks(condition)
        for other in others:
            c = computed[other] = self.pairs(condition, reference, other, tasks)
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
        return lines, computed

    def best_fixed(self, condition: str) -> str | None:
        compared = self.compared_tasks(condition)
        means = {}
        for s in self.fixed_strategies():  # the ranking needs the means only, not their intervals
            rows = [r for t in compared if (r := self.by[(condition, t, s)])]
            if rows:
                means[s] = self._task_mean(rows)
        return max(means, key=means.get) if means and compared else None

    def aac_comparisons(self) -> tuple[list[str], list[str]]:
        """The AAC comparison table and one verdict line per condition."""
        verdicts, lines = (
            [],
            [
                "| condition | comparison | pairs | first only | second only | difference, pp [95% CI] "
                "| exact McNemar p | Holm p | MDD (pp) |",
                "|---|---|---|---|---|---|---|---|---|",
            ],
        )
        fixed = self.fixed_strategies()
        for condition in self.conditions():
            best = self.best_fixed(condition)
            if best is None or not any(self.by[(condition, t, "aac")] for t in self.tasks(condition)):
                continue
            full = next((s for s, h in fixed.items() if h == HORIZON), None)
            others = [best] + [s for s in [full] if s and s != best]
            others += [s for s in self.strategies() if s not in (*others, "aac")]
            rows, computed = self.comparison_rows(condition, "aac", others)
            lines += rows
            verdicts.append(self.verdict(condition, best, computed[best]))
        return [*lines, ""], verdicts

    def verdict(self, condition: str, best: str, c: dict) -> str:
        """One sentence, from the numbers (`c`: pairs(condition, "aac", best)): did AAC beat the best fixed
        h, relative to the interval?"""
        tasks = self.compared_tasks(condition)
        if not c["n"]:
            return f"- `{condition}`: AAC and {best} share no paired episodes; no verdict."
        diff, low, high = (100 * c[k] for k in ("difference", "low", "high"))
        if low > 0:
            outcome = "AAC beat it: the interval lies above 0"
        elif high < 0:
            outcome = "AAC lost to it: the interval lies below 0"
        else:
            outcome = "no difference is resolved: the interval contains 0"
        return (
            f"- `{condition}` ({', '.join(tasks)}; {c['n']} pairs): AAC minus the best fixed h ({best}) = "
            f"{diff:+.1f} pp, 95% CI [{low:+.1f}, {high:+.1f}], exact McNemar p = {c['p']:.3g}; {outcome}"
            + ("." if c["mdd"] is None else f" (the design detects about {100 * c['mdd']:.0f} pp here).")
        )

    def aac_terms(self) -> list[str]:
        """Which term set AAC's h*: the entropy rule (h_entropy) or the motion bound (xi)."""
        lines = [
            "h* = max(h_entropy, xi): the entropy elbow or the motion lower bound, whichever is longer; a tie "
            "means both gave the same h*.",
            "",
            "| condition | task | strategy | replans | mean h* | mean h_entropy | mean xi | set by xi | by entropy "
            "| tie |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for (condition, task, strategy), pairs in self.records.items():
            recs = [r for _, r in pairs]
            if not recs or "h_entropy" not in recs[0].extra:
                continue
            xi, entropy, tie = bound_shares(recs)
            lines.append(
                f"| {condition} | {task} | {strategy} | {len(recs)} | {np.mean([r.chunk_size for r in recs]):.1f} | "
                f"{np.mean([r.extra['h_entropy'] for r in recs]):.1f} | {np.mean([r.extra['xi'] for r in recs]):.1f} | "
                f"{100 * xi:.0f}% | {100 * entropy:.0f}% | {100 * tie:.0f}% |"
            )
        return [*lines, ""]

    def cost_table(self) -> list[str]:
        lines = [
            "| strategy | samples per replan | ms per replan (mean / median) | replans per episode "
            "| samples per episode | mean executed chunk |",
            "|---|---|---|---|---|---|",
        ]
        for s in self.strategies() + self.strategies(ablation=True):
            recs = [r for (_, _, name), pairs in self.records.items() if name == s for _, r in pairs]
            eps = [e.result for e in self.episodes if e.result.strategy == s]
            if not recs:
                continue
            ms = [r.ms for r in recs]
            lines.append(
                f"| {s} | {np.mean([r.num_samples for r in recs]):.1f} | {np.mean(ms):.1f} / {np.median(ms):.1f} | "
                f"{np.mean([r.num_replans for r in eps]):.1f} | {np.mean([r.num_samples for r in eps]):.1f} | "
                f"{np.mean([r.chunk_size for r in recs]):.1f} |"
            )
        return [*lines, ""]

    def equal_compute(self) -> list[str]:
        """Success against samples drawn per episode: what each strategy bought with its inference budget."""
        lines = [
            "| condition | strategy | samples per episode | success [95% CI] |",
            "|---|---|---|---|",
        ]
        for condition in self.conditions():
            tasks = self.compared_tasks(condition)
            rows = []
            for s in self.strategies() + self.strategies(ablation=True):
                eps = [e.result for t in tasks for e in self.by[(condition, t, s)]]
                avg = self.average(condition, s, tasks) if eps else None
                if avg:
                    rows.append((np.mean([r.num_samples for r in eps]), s, avg))
            for samples, s, (mean, low, high) in sorted(rows):
                lines.append(
                    f"| {condition} | {s} | {samples:.0f} | {100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] |"
                )
        return [*lines, ""]

    def seed_spread(self) -> list[str]:
        """Success per (training seed, noise seed) block on the compared tasks: what the seeds alone move."""
        blocks = sorted({e.block.seeds for e in self.episodes})
        header = " | ".join(f"T{t}/N{n}" for t, n in blocks)
        lines = [
            f"| condition | task | strategy | {header} | max - min (pp) |",
            "|---" * (len(blocks) + 4) + "|",
        ]
        for condition in self.conditions():
            for t in self.compared_tasks(condition):
                for s in self.strategies():
                    rates = []
                    for block in blocks:
                        rows = [
                            e.result.success for e in self.by[(condition, t, s)] if e.block.seeds == block
                        ]
                        rates.append(100 * np.mean(rows) if rows else float("nan"))
                    if all(np.isnan(rates)):
                        continue
                    cells = " | ".join("—" if np.isnan(r) else f"{r:.0f}" for r in rates)
                    spread = np.nanmax(rates) - np.nanmin(rates)
                    lines.append(f"| {condition} | {t} | {s} | {cells} | {spread:.0f} |")
        return [*lines, ""]

    def ablation_table(self, names: Sequence[str]) -> list[str]:
        """AAC variants on the blocks the ablation ran, with the main grid's `aac` (N = 20, alpha = 3) on the
        same blocks."""
        lines = []
        variants = [n for n in names if n != "aac"]
        for condition in self.conditions():
            tasks = [t for t in self.tasks(condition) if any(self.by[(condition, t, v)] for v in variants)]
            if not tasks:
                continue
            blocks = {e.block.seeds for v in variants for t in tasks for e in self.by[(condition, t, v)]}
            lines += [
                f"Condition `{condition}`, blocks (training seed, noise seed) {sorted(blocks)}:",
                "",
                "| variant | "
                + " | ".join(tasks)
                + " | average [95% CI] | ms per replan | samples per episode "
                "| mean h* | h* set by xi alone |",
                "|---" * (len(tasks) + 6) + "|",
            ]
            for name in names:
                rows = {
                    t: [e for e in self.by[(condition, t, name)] if e.block.seeds in blocks] for t in tasks
                }
                present = [r for r in rows.values() if r]
                if not present:
                    continue
                mean, low, high = self.average(condition, name, tasks, blocks)
                recs = [r for t in tasks for b, r in self.records[(condition, t, name)] if b.seeds in blocks]
                samples = np.mean([e.result.num_samples for r in present for e in r])
                xi = bound_shares(recs)[0] if recs else float("nan")
                ms = np.mean([r.ms for r in recs]) if recs else float("nan")
                size = np.mean([r.chunk_size for r in recs]) if recs else float("nan")
                cells = [_cell(r) if r else "—" for r in rows.values()]
                lines.append(
                    f"| {name} | "
                    + " | ".join(cells)
                    + f" | {100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] | "
                    f"{ms:.1f} | {samples:.0f} | {size:.1f} | {100 * xi:.0f}% |"
                )
            lines.append("")
        return lines

    def figure_lines(self) -> list[str]:
        lines = []
        fixed = self.fixed_strategies()
        for condition in self.conditions():
            for t in self.compared_tasks(condition):
                summary = summarize([e.result for s in self.strategies() for e in self.by[(condition, t, s)]])
                if fixed and any(s in summary for s in fixed):
                    path = success_vs_chunk_size(
                        summary,
                        self.figures / f"success_vs_h_{condition}_{t}.png",
                        HORIZON,
                        f"{t} ({condition}): success vs fixed h",
                    )
                    lines.append(f"![{t} {condition} success vs h](figures/{path.name})")
                recs = [r for _, r in self.records[(condition, t, "aac")]]
                if len({r.chunk_size for r in recs}) > 1:
                    path = chunk_size_heatmap(
                        recs,
                        self.figures / f"heatmap_{condition}_{t}_aac.png",
                        HORIZON,
                        f"{t} ({condition}) / aac: chunk sizes over the episode",
                    )
                    lines.append(f"![{t} {condition} aac heatmap](figures/{path.name})")
        return [*lines, ""]

    # the whole report -------------------------------------------------------------------------------
    def build(self, header: Sequence[str] = (), performance: Sequence[str] = ()) -> str:
        lines: list[str] = ["# Results", "", *header]
        for condition in self.conditions():
            if not self.tasks(condition):
                continue  # only ablation variants ran there
            lines += [
                f"## Success rate: `{condition}`",
                "",
                "%, Wilson 95% interval per cell (n paired episodes per cell in the header); the average over "
                "the tasks where a comparison is made, with a 95% bootstrap interval that resamples seed "
                "blocks (training seed x noise seed) and then episodes within them (one draw of blocks for all tasks "
                "when they share them). "
                "Best per column in bold.",
                "",
                *self.success_table(condition),
            ]
        lines += [
            "## Paired comparisons: AAC against every other strategy",
            "",
            "Pooled over the tasks where a comparison is made. First the best fixed h of that condition "
            "(chosen on these same episodes, which favours it), then h = 16, then the rest. Difference = "
            "first minus second, task-averaged, with the seed-block bootstrap interval. Holm's correction "
            "runs over every test in this table. MDD: the smallest difference this many pairs detects "
            "(alpha 0.05, power 0.8) at the observed discordant rate. The counts, McNemar p and MDD pool the "
            "pairs of all compared tasks, the difference averages over tasks (the same when one task is "
            "compared). McNemar treats pairs as independent given the policy; pairs of one training seed "
            "share its weights, so p speaks for these trained policies, the interval (over seed blocks) a "
            "little more widely.",
            "",
        ]
        table, verdicts = self.aac_comparisons()
        lines += table
        if verdicts:
            lines += ["Verdict, computed from the rows above:", "", *verdicts, ""]
        lines += ["## Success at equal compute (samples drawn per episode)", "", *self.equal_compute()]
        lines += [
            "## Seed blocks: success per training seed T and noise seed N",
            "",
            "Each block has its own initial states, so a column differs from another by the policy's noise, "
            "the states and (across T) the trained weights.",
            "",
            *self.seed_spread(),
        ]
        lines += ["## Which term set AAC's chunk size", "", *self.aac_terms()]
        ablations = self.strategies(ablation=True)
        by_n = [n for n in ["aac_n1", "aac_n5", "aac_n10", "aac", "aac_n40"] if n in ablations or n == "aac"]
        by_alpha = [
            n for n in ["aac_alpha1p5", "aac", "aac_alpha6", "aac_alpha_auto"] if n in ablations or n == "aac"
        ]
        if len(by_n) > 1:
            lines += ["## Ablation: number of samples N (alpha = 3)", "", *self.ablation_table(by_n)]
        if len(by_alpha) > 1:
            lines += ["## Ablation: alpha (N = 20)", "", *self.ablation_table(by_alpha)]
        lines += ["## Inference cost (measured inside the rollouts, two evaluations sharing 2 cores)", ""]
        lines += [*self.cost_table(), *performance, "## Figures", "", *self.figure_lines()]
        text = "\n".join(lines) + "\n"
        adjusted = holm_bonferroni([p for _, p in self.family]) if self.family else []
        for (token, _), p in zip(self.family, adjusted, strict=True):
            text = text.replace(token, f"{p:.3g}")
        self.family = []
        return text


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
    """The CSVs the report reads, gzip-compressed under <out_dir>/records with the same layout, so the
    report can be rebuilt from them (`scripts/report.py <out_dir>/records --out <out_dir>`)."""
    root, dest = Path(root), Path(out_dir) / "records"
    if dest.exists():  # a previous copy may hold parts this run no longer has
        shutil.rmtree(dest)
    grid = root / "grid.json"
    parts = set(json.loads(grid.read_text())["parts"]) if grid.exists() else None
    for path in sorted(root.glob("*/*/seed*/noise*/*/*.csv*")):
        if path.name.split(".")[0] not in ("episodes", "records"):
            continue
        if parts is not None and path.relative_to(root).parts[0] not in parts:
            continue
        target = dest / path.relative_to(root)
        target = target if target.name.endswith(".gz") else target.with_name(target.name + ".gz")
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(target) as tmp:
            if path.name.endswith(".gz"):
                shutil.copyfile(path, tmp)
            else:
                with open(path, "rb") as src, gzip.GzipFile(tmp, "wb", mtime=0) as out:
                    shutil.copyfileobj(src, out)
    return dest


def wall_seconds(invocations: Sequence[dict]) -> float:
    """Length of the union of the invocations' [started, started + seconds] intervals: two invocations
    running side by side on one root take the wall time of one."""
    spans = sorted((i["started"], i["started"] + i["seconds"]) for i in invocations)
    total, end = 0.0, float("-inf")
    for start, stop in spans:
        total += max(0.0, stop - max(start, end))
        end = max(end, stop)
    return total


def run_header(root: str | Path, command: str = "", actual: dict | None = None) -> list[str]:
    """How to reproduce the run and how long it took (<root>/invocations.json), and its grid (<root>/grid.json)."""
    root = Path(root)
    log = root / "invocations.json"
    invocations = json.loads(log.read_text()) if log.exists() else []
    command = command or next((i["command"] for i in reversed(invocations) if i.get("command")), "")
    lines = []
    if command:
        lines.append(f"Reproduce with `{command}` (resumable: rerun it after an interruption).")
    if invocations:
        hours = wall_seconds(invocations) / 3600
        notes = "; ".join(
            f"{i['seconds'] / 60:.0f} min{': ' + i['note'] if i.get('note') else ''}" for i in invocations
        )
        lines.append(
            f"Wall time of the run: {hours:.2f} h from the first start to the last end, over "
            f"{len(invocations)} invocation(s), overlapping ones counted once ({notes})."
        )
    lines.append("")
    grid = root / "grid.json"
    if grid.exists():
        full = Path(__file__).resolve().parents[2] / "configs" / "grid" / "full.yaml"
        lines += grid_description(json.loads(grid.read_text()), full, actual)
    return lines


def write_report(root: str | Path, out_dir: str | Path, command: str = "", copy: bool = True) -> str:
    """results.md (and figures/, records/, perf/) in `out_dir` from the benchmark under `root`."""
    root, out_dir = Path(root), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    in_place = root.resolve() in (
        out_dir.resolve(),
        (out_dir / "records").resolve(),
    )  # rebuilding from the copy
    source = copy_records(root, out_dir) if copy and not in_place else root
    for name in ("perf", "grid.json", "invocations.json"):  # what the header and Performance section read
        src = root / name
        if copy and not in_place and src.exists():
            if src.is_dir():
                shutil.copytree(src, out_dir / "records" / name, dirs_exist_ok=True)
            else:
                shutil.copyfile(src, out_dir / "records" / name)
    meta = root if (root / "grid.json").exists() or (root / "perf").exists() else root / "records"
    episodes, records = load_benchmark(source)
    report = BenchmarkReport(episodes, records, out_dir)
    text = report.build(run_header(meta, command, report.cell_sizes()), performance_section(meta / "perf"))
    with atomic_path(out_dir / "results.md") as tmp:
        tmp.write_text(text)
    return text


def is_benchmark_root(root: str | Path) -> bool:
    return any(Path(root).glob("*/*/seed*/noise*/*/episodes.csv*"))


def grid_description(
    grid: dict, full_grid: str | Path | None = None, actual: dict | None = None
) -> list[str]:
    """What this run evaluated per (condition, task) cell, against the full grid's config: what it left out.
    `grid`: a BenchmarkConfig as a dict (the run's grid.json)."""
    lines = [
        "## The grid",
        "",
        f"Policy: `experiment={grid['experiment']}`, trained once per training seed.",
        "",
    ]
    for name, p in grid["parts"].items():
        lines.append(
            f"- part `{name}`: {', '.join(p['strategies'])} on {', '.join(p['tasks'])} under "
            f"{', '.join(p['conditions'])}; training seeds {p['train_seeds']} x noise seeds {p['noise_seeds']} "
            f"x {p['episodes']} initial states"
        )
    lines.append("")
    full = None
    if full_grid is not None and Path(full_grid).exists():
        from omegaconf import OmegaConf

        full = OmegaConf.to_container(OmegaConf.load(full_grid), resolve=False)["parts"]

    def cells(parts) -> dict:
        out = defaultdict(lambda: [0, set()])
        for p in parts:
            if all(g.endswith("ablation") for g in p["strategies"]):
                continue  # the ablations are tabled on their own
            for c in p["conditions"]:
                for t in p["tasks"]:
                    out[(c, t)][0] += len(p["train_seeds"]) * len(p["noise_seeds"]) * p["episodes"]
                    out[(c, t)][1] |= set(p["strategies"])
        return out

    here = cells(grid["parts"].values())
    wanted = cells(full.values()) if full else {}
    keys = sorted(set(here) | set(wanted))
    lines += [
        "| condition | task | paired episodes per strategy: planned | run | in the full grid "
        "| strategy groups left out |",
        "|---|---|---|---|---|---|",
    ]
    for c, t in keys:
        n, groups = here.get((c, t), (0, set()))
        ran = (actual or {}).get((c, t), 0)
        m, full_groups = wanted.get((c, t), (0, set()))
        missing = sorted(g for g in full_groups if g not in groups)
        lines.append(
            f"| {c} | {t} | {n or '— (not run)'} | {ran or '—'} | {m or '—'} | {', '.join(missing) or '—'} |"
        )
    return [*lines, ""]
