"""The statistics of a report, computed once from a `Run`: which cells exist, rates, task averages with
their intervals, paired comparisons, the best fixed h, and the family of tests that Holm's correction runs
over. What a strategy is (fixed and its h, AAC, an ablation variant) comes from the run's descriptions,
never from its name. Nothing here writes or formats.

Intervals never rest on two seed blocks (`vla.report.intervals`); suite averages take the bootstrap over tasks."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from vla.eval.stats import (
    bootstrap_ci,
    cluster_bootstrap_ci,
    mcnemar_exact,
    minimum_detectable_difference,
)
from vla.eval.task_stats import task_bootstrap_ci
from vla.report.figures import fixed_chunk_sizes
from vla.report.intervals import interval_kind
from vla.report.sources import Episode, Run
from vla.types import ReplanRecord

BAND = (0.5, 0.9)  # the paper's regime: base success at h = H on the main states (issue #13)
SATURATION = 0.10  # a task is compared unless every strategy is below 10% or every one above 90%


def ordered(values) -> list:
    return list(dict.fromkeys(values))


def bound_shares(records: Sequence[ReplanRecord]) -> tuple[float, float, float]:
    """Fractions of AAC replans whose h* the motion bound set alone (xi > h_entropy), the entropy elbow set
    alone (h_entropy > xi), and both (equal)."""
    xi = np.array([r.extra["xi"] for r in records])
    he = np.array([r.extra["h_entropy"] for r in records])
    return float(np.mean(xi > he)), float(np.mean(he > xi)), float(np.mean(xi == he))


def wall_seconds(invocations: Sequence[dict]) -> float:
    """Length of the union of the invocations' [started, started + seconds] intervals: two invocations
    running side by side on one root take the wall time of one."""
    spans = sorted((i["started"], i["started"] + i["seconds"]) for i in invocations)
    total, end = 0.0, float("-inf")
    for start, stop in spans:
        total += max(0.0, stop - max(start, end))
        end = max(end, stop)
    return total


@dataclass
class Comparison:
    """`first` against `second` under `condition`, pooled over the compared tasks (`Analysis.pairs`)."""

    condition: str
    first: str
    second: str
    stats: dict


class Analysis:
    """Cells per condition, pooling every part of the grid that ran that condition (parts only split the
    work: a (condition, training seed, noise seed) block is evaluated in exactly one part)."""

    def __init__(self, run: Run) -> None:
        # an episode whose env worker kept dying has no outcome: its initial state leaves every strategy's
        # tables (vla.eval.stats.usable_pairs), so that pairs stay pairs and no arm carries its failure
        errored = {e.key for e in run.episodes if e.result.error}
        self.run, self.horizon = run, run.horizon
        self.episodes = [e for e in run.episodes if e.key not in errored]
        self.dropped = len(errored)
        self.by = defaultdict(list)  # (condition, task, strategy) -> episodes
        for e in self.episodes:
            self.by[(e.block.condition, e.result.task, e.result.strategy)].append(e)
        self._averages: dict[tuple, tuple[float, float, float]] = {}  # `average`'s whole-cell results
        self._group_averages: dict[tuple, tuple[float, float, float]] = {}  # `average_of_groups`'s
        self.records = defaultdict(list)  # (condition, task, strategy) -> [(block, record)]
        for (block, task, strategy), recs in run.records.items():
            self.records[(block.condition, task, strategy)] += [(block, r) for r in recs]

    # what the strategies are ------------------------------------------------------------------------
    def describe(self, strategy: str) -> dict:
        return self.run.strategies.get(strategy, {})

    def is_ablation(self, strategy: str) -> bool:
        return self.describe(strategy).get("role") == "ablation"

    def strategies(self, ablation: bool = False) -> list[str]:
        return [
            s for s in ordered(e.result.strategy for e in self.episodes) if self.is_ablation(s) == ablation
        ]

    def fixed_strategies(self) -> dict[str, int]:
        """Fixed-chunk strategies and their h."""
        return fixed_chunk_sizes({s: self.describe(s) for s in self.strategies()})

    @property
    def base(self) -> str | None:
        """The fixed strategy at h = H, the base policy's own chunk (None where none ran)."""
        return next((s for s, h in self.fixed_strategies().items() if h == self.horizon), None)

    @property
    def aac(self) -> str | None:
        """The main AAC strategy (the paper's settings), against which everything is compared."""
        return next((s for s in self.strategies() if self.describe(s).get("kind") == "aac"), None)

    def ablation_series(self, parameter: str) -> list[str]:
        """The main AAC and the ablation variants that differ from it in `parameter` only (num_samples or
        alpha), ordered by that parameter ('auto' last)."""
        main = self.describe(self.aac) if self.aac else {}
        other = {"num_samples": "alpha", "alpha": "num_samples"}[parameter]
        names = [self.aac] if self.aac else []
        for s in self.strategies(ablation=True):
            d = self.describe(s)
            if (
                d.get("kind") == "aac"
                and d.get(other) == main.get(other)
                and d.get(parameter) != main.get(parameter)
            ):
                names.append(s)

        def order(name: str) -> tuple:
            value = self.describe(name).get(parameter)
            return (1, 0.0) if isinstance(value, str) else (0, float(value))

        return sorted(names, key=order)

    # selections -------------------------------------------------------------------------------------
    def conditions(self) -> list[str]:
        order = {"nominal": 0}
        found = ordered(e.block.condition for e in self.episodes)
        return sorted(found, key=lambda c: (order.get(c, 1), found.index(c)))

    def tasks(self, condition: str) -> list[str]:
        """Tasks of a condition, the most-evaluated first."""
        count = defaultdict(int)
        for e in self.episodes:
            if e.block.condition == condition and not self.is_ablation(e.result.strategy):
                count[e.result.task] += 1
        return sorted(count, key=lambda t: -count[t])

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
            if rows and not self.is_ablation(strategy):  # `by` is a defaultdict: lookups leave empty lists
                out[(condition, task)] = min(out.get((condition, task), len(rows)), len(rows))
        return out

    def rate(self, condition: str, task: str, strategy: str) -> float | None:
        rows = self.by[(condition, task, strategy)]
        return float(np.mean([e.result.success for e in rows])) if rows else None

    def compared_tasks(self, condition: str) -> list[str]:
        """Tasks whose success is not saturated (SATURATION): where a comparison is made."""
        out = []
        for t in self.tasks(condition):
            rates = [r for s in self.strategies() if (r := self.rate(condition, t, s)) is not None]
            if rates and not (all(r < SATURATION for r in rates) or all(r > 1 - SATURATION for r in rates)):
                out.append(t)
        return out

    # statistics -------------------------------------------------------------------------------------
    def average(
        self,
        condition: str,
        strategy: str,
        tasks: Sequence[str] | None = None,
        blocks=None,
        keys=None,
        over_tasks: bool = False,
    ) -> tuple[float, float, float] | None:
        """Task-averaged success with its interval (`interval_kind`; `over_tasks`: the bootstrap over
        tasks whatever the blocks, as a suite's average takes), optionally on some blocks, or on some
        initial states (`Episode.key`s), only. The whole-cell averages are kept: the success table, the
        suite table, results.json and the figures ask for the same ones, and each is a bootstrap."""
        order = tuple(tasks or self.tasks(condition))
        whole, memo = blocks is None and keys is None, (condition, strategy, order, over_tasks)
        if whole and memo in self._averages:
            return self._averages[memo]
        rows, names = [], []
        for t in order:
            r = [
                e
                for e in self.by[(condition, t, strategy)]
                if (blocks is None or e.block.seeds in blocks) and (keys is None or e.key in keys)
            ]
            if r:
                rows.append(r)
                names.append(t)
        if not rows:
            return None
        mean = self.task_mean(rows)
        low, high = self._interval(rows, names, over_tasks)
        if whole:
            self._averages[memo] = (mean, low, high)
        return mean, low, high

    def _interval(self, rows: Sequence[Sequence[Episode]], names: Sequence[str], over_tasks: bool) -> tuple:
        """The interval of a task average of successes (`interval_kind` says which)."""
        kind = interval_kind([len({e.block.seeds for e in r}) for r in rows], over_tasks)
        if kind == "tasks":
            return task_bootstrap_ci(
                [np.mean([e.result.success for e in r]) for r in rows], [self.suite_of(t) for t in names]
            )
        if kind == "episodes":
            return bootstrap_ci(self.blocks(rows[0]))
        outcomes, shared = self._stratum(rows)
        return cluster_bootstrap_ci(outcomes, shared_blocks=shared)

    def suite_of(self, task: str) -> str:
        """The suite (a grid policy serving several tasks, `policy_tasks`) a task belongs to: the stratum a
        bootstrap over tasks resamples within; '' for a task no such policy serves."""
        groups = (self.run.grid or {}).get("policy_tasks") or {}
        return next((g for g, tasks in groups.items() if len(tasks) > 1 and task in tasks), "")

    def _stratum(self, rows: Sequence[Sequence[Episode]]) -> tuple[list[list[list[float]]], bool]:
        """Per-task outcomes by seed block, and whether every task has the same blocks (shared_blocks)."""
        keys = [sorted({e.block.seeds for e in r}) for r in rows]
        return [self.blocks(r) for r in rows], all(k == keys[0] for k in keys)

    def average_of_groups(
        self, condition: str, arms: Mapping[str, tuple[str, Sequence[str]]]
    ) -> tuple[float, float, float] | None:
        """The mean over groups of each group's task-averaged success, for {group: (strategy, tasks)} (a
        LIBERO suite each, with its own policy and the arm it runs): each group weighs the same whatever its
        task count, with the bootstrap over tasks stratified by group (`task_bootstrap_ci`, groups weighing
        the same). None unless every group has episodes."""
        memo = (condition, tuple((strategy, tuple(tasks)) for strategy, tasks in arms.values()))
        if memo in self._group_averages:  # the suite table and results.json both ask
            return self._group_averages[memo]
        means, values, strata = [], [], []
        for group, (strategy, tasks) in arms.items():
            rows = [r for t in tasks if (r := self.by[(condition, t, strategy)])]
            if not rows:
                return None
            means.append(self.task_mean(rows))
            values += [np.mean([e.result.success for e in r]) for r in rows]
            strata += [group] * len(rows)
        if not means:
            return None
        interval = task_bootstrap_ci(values, strata, weigh_strata=True)
        self._group_averages[memo] = (float(np.mean(means)), *interval)
        return self._group_averages[memo]

    def shared_keys(self, condition: str, tasks: Sequence[str], names: Sequence[str]) -> set[tuple]:
        """The initial states (`Episode.key`s) on `tasks` that every strategy in `names` that ran there has:
        rows run on different numbers of states are compared on these only."""
        found = [{e.key for t in tasks for e in self.by[(condition, t, n)]} for n in names]
        found = [k for k in found if k]
        return set.intersection(*found) if found else set()

    @staticmethod
    def task_mean(rows_by_task: Sequence[Sequence[Episode]]) -> float:
        return float(np.mean([np.mean([e.result.success for e in r]) for r in rows_by_task]))

    def pairs(
        self,
        condition: str,
        a: str,
        b: str,
        tasks: Sequence[str] | None = None,
        train_seed: int | None = None,
        parts: set[str] | None = None,
    ) -> dict:
        """Paired outcomes of strategies a and b, pooled over tasks (of one training seed, of some parts
        only, when given): counts, difference, intervals, p."""

        diffs_by_task, block_keys, names = [], [], []
        for t in tasks or self.tasks(condition):
            grouped = self.paired_diffs(condition, a, b, t, train_seed, parts)
            if grouped:
                diffs_by_task.append([grouped[g] for g in sorted(grouped)])
                block_keys.append(sorted(grouped))
                names.append(t)
        flat = [d for blocks in diffs_by_task for block in blocks for d in block]
        if not flat:
            return {"n": 0}
        n, a_only, b_only = len(flat), sum(d > 0 for d in flat), sum(d < 0 for d in flat)
        per_task = [float(np.mean(np.concatenate(blocks))) for blocks in diffs_by_task]
        kind = interval_kind([len(blocks) for blocks in diffs_by_task])
        if kind == "tasks":
            low, high = task_bootstrap_ci(per_task, [self.suite_of(t) for t in names])
        elif kind == "episodes":
            low, high = bootstrap_ci(diffs_by_task[0])
        else:
            shared = all(k == block_keys[0] for k in block_keys)
            low, high = cluster_bootstrap_ci(diffs_by_task, shared_blocks=shared)
        by_block = defaultdict(list)
        for blocks, keys in zip(diffs_by_task, block_keys, strict=True):
            for block, key in zip(blocks, keys, strict=True):
                by_block[key].append(float(np.mean(block)))
        return {
            "n": n,
            "a_only": a_only,
            "b_only": b_only,
            "difference": float(np.mean(per_task)),
            "low": low,
            "high": high,
            "interval": kind,  # how [low, high] was drawn (`interval_kind`)
            "p": mcnemar_exact(a_only, b_only),
            "diffs": flat,  # the paired differences, task by task, seed block by seed block
            "task_differences": dict(zip(names, per_task, strict=True)),
            # per seed block, the task-averaged difference within it (the tasks that block has)
            "by_block": {k: float(np.mean(v)) for k, v in sorted(by_block.items())},
            # at the observed discordant rate; undefined when the two never disagreed
            "mdd": minimum_detectable_difference(n, (a_only + b_only) / n) if a_only + b_only else None,
        }

    def paired_diffs(
        self,
        condition: str,
        a: str,
        b: str,
        task: str,
        train_seed: int | None = None,
        parts: set[str] | None = None,
    ) -> dict[tuple[int, int], list[float]]:
        """Per seed block, the success differences a - b (-1, 0, 1) of the initial states both ran on `task`
        (of one training seed, of some parts only, when given), in the order of their states."""

        def keep(e: Episode) -> bool:
            return (train_seed is None or e.block.train_seed == train_seed) and (
                parts is None or e.block.part in parts
            )

        ra = {e.key: e for e in self.by[(condition, task, a)] if keep(e)}
        rb = {e.key: e for e in self.by[(condition, task, b)] if keep(e)}
        grouped = defaultdict(list)
        for k in sorted(set(ra) & set(rb)):
            grouped[(k[1], k[2])].append(float(ra[k].result.success) - float(rb[k].result.success))
        return dict(grouped)

    def best_fixed(self, condition: str) -> str | None:
        compared = self.compared_tasks(condition)
        means = {}
        for s in self.fixed_strategies():  # the ranking needs the means only, not their intervals
            rows = [r for t in compared if (r := self.by[(condition, t, s)])]
            if rows:
                means[s] = self.task_mean(rows)
        return max(means, key=means.get) if means and compared else None

    def aac_comparisons(self) -> tuple[list[Comparison], dict[str, Comparison]]:
        """AAC against every other strategy per condition (the best fixed h first, then h = H, then the
        rest), and per condition the comparison with the best fixed h that its verdict rests on."""
        rows, against_best = [], {}
        aac, full = self.aac, self.base
        for condition in self.conditions():
            best = self.best_fixed(condition)
            if (
                aac is None
                or best is None
                or not any(self.by[(condition, t, aac)] for t in self.tasks(condition))
            ):
                continue
            others = [best] + [s for s in [full] if s and s != best]
            others += [s for s in self.strategies() if s not in (*others, aac)]
            tasks = self.compared_tasks(condition)
            for other in others:
                c = Comparison(condition, aac, other, self.pairs(condition, aac, other, tasks))
                if other == best:
                    against_best[condition] = c
                if c.stats["n"]:
                    rows.append(c)
        return rows, against_best


def head_of(heads: dict, task: str) -> str | None:
    """The head kind of the policy evaluated on `task` (grid.json's `heads`: per task, or `all`)."""
    return heads.get(task, heads.get("all"))


def base_success(a: Analysis) -> list[dict]:
    """Per cell: pairs and the base policy's success at h = H (what the regime is). A cell is (task,
    condition), or (task, condition, training seed) where a registered test's cells are (`cells:
    task_seed`), since those are the cells its paired differences come from."""
    full = a.base
    split = any(spec.get("cells") == "task_seed" for spec in (a.run.grid or {}).get("primary") or [])
    out = []
    for condition in a.conditions():
        for task in a.tasks(condition):
            rows = a.by[(condition, task, full)] if full else []
            seeds = sorted({e.block.train_seed for e in rows}) if split else [None]
            for seed in seeds or [None]:
                out.append(_base_cell(a, condition, task, seed))
    return out


def _base_cell(a: Analysis, condition: str, task: str, seed: int | None) -> dict:
    """One cell of `base_success`; `seed` None pools the training seeds."""
    rows = [e for e in a.by[(condition, task, a.base)] if seed is None or e.block.train_seed == seed]
    rate = float(np.mean([e.result.success for e in rows])) if a.base and rows else None
    if seed is None:
        pairs = a.cell_sizes().get((condition, task), 0)
    else:
        pairs = min(
            sum(e.block.train_seed == seed for e in a.by[(condition, task, s)])
            for s in a.strategies()
            if a.by[(condition, task, s)]
        )
    cell = {"task": task, "condition": condition}
    cell |= {} if seed is None else {"train_seed": seed}
    return {
        **cell,
        "head": head_of((a.run.grid or {}).get("heads") or {}, task),
        "pairs": pairs,
        "base_success_h16": rate,
        "in_band": None if rate is None else bool(BAND[0] <= rate <= BAND[1]),
    }
