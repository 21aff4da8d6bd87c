"""Markdown tables: one renderer per table, each fed numbers computed elsewhere (vla.eval.stats,
vla.report.analysis). Nothing here computes a statistic."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vla.eval.stats import holm_bonferroni, wilson_interval
from vla.report.analysis import SATURATION, Analysis, Comparison, bound_shares
from vla.report.blocks import average_interval_kind, block_values
from vla.report.sources import Episode


# The success table of one evaluation -------------------------------------------------------------------------------------------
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


# The benchmark's tables -----------------------------------------------------------------------------------
WIDE_TABLE = 6  # tasks beyond which a table turns: a row per task instead of a column


def _by_strategy(table: dict[str, list[str]], heads: Sequence[str], last: str, item: str) -> list[str]:
    """A {strategy: a cell per head, then the `last` column's} table: a row per strategy while there are at
    most WIDE_TABLE heads, else turned, a row per head (`item` names them) and the `last` row in bold."""
    if len(heads) <= WIDE_TABLE:
        lines = ["| strategy | " + " | ".join([*heads, last]) + " |", "|---" * (len(heads) + 2) + "|"]
        return lines + [f"| {s} | " + " | ".join(cells) + " |" for s, cells in table.items()]
    lines = [f"| {item} | " + " | ".join(table) + " |", "|---" * (len(table) + 1) + "|"]
    for i, head in enumerate([*heads, f"**{last}**"]):
        lines.append(f"| {head} | " + " | ".join(cells[i] for cells in table.values()) + " |")
    return lines


def _cell(rows: Sequence[Episode]) -> str:
    wins, n = sum(e.result.success for e in rows), len(rows)
    low, high = wilson_interval(wins, n)
    return f"{100 * wins / n:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def success_table(a: Analysis, condition: str) -> list[str]:
    tasks, strategies = a.tasks(condition), a.strategies()
    compared = a.compared_tasks(condition)
    averages = {s: avg for s in strategies if (avg := a.average(condition, s, compared or tasks)) is not None}
    best = {
        t: max((r for s in strategies if (r := a.rate(condition, t, s)) is not None), default=None)
        for t in tasks
    }
    best_avg = max(v[0] for v in averages.values()) if averages else None
    heads = []
    for t in tasks:
        counts = sorted({len(a.by[(condition, t, s)]) for s in strategies} - {0})
        n = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
        heads.append(f"{t} (n = {n})")
    saturated = [t for t in tasks if t not in compared]
    if compared and compared != tasks:
        avg_head = "average of " + (
            ", ".join(compared) if len(tasks) <= WIDE_TABLE else f"the {len(compared)} compared tasks"
        )
    else:
        avg_head = "average of all tasks"
    grid = {}  # strategy -> its cells, one per task, then the average
    for s in strategies:
        cells = []
        for t in tasks:
            rows = a.by[(condition, t, s)]
            text = _cell(rows) if rows else "—"
            cells.append(f"**{text}**" if rows and a.rate(condition, t, s) == best[t] else text)
        if s in averages:
            mean, low, high = averages[s]
            text = f"{100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}]"
            cells.append(f"**{text}**" if mean == best_avg else text)
        else:
            cells.append("—")
        grid[s] = cells
    lines = [*_by_strategy(grid, heads, avg_head, "task"), ""]
    if saturated:
        lines.append(
            f"Saturated (every strategy below {100 * SATURATION:.0f}% or every one above "
            f"{100 - 100 * SATURATION:.0f}%): {', '.join(saturated)}; no comparison is made there."
        )
    return [*lines, ""]


def block_label(seeds: tuple[int, int]) -> str:
    return f"T{seeds[0]}/N{seeds[1]}"


def comparison_table(comparisons: Sequence[Comparison], holm: Sequence[float]) -> list[str]:
    """AAC against every other strategy; where an interval could not rest on the seed blocks (two of them),
    each block's own difference in a last column."""
    by_block = any(c.stats.get("interval", "blocks") != "blocks" for c in comparisons)
    lines = [
        "| condition | comparison | pairs | first only | second only | difference, pp [95% CI] "
        "| exact McNemar p | Holm p | MDD (pp) |" + (" per seed block (pp) |" if by_block else ""),
        "|---" * (10 if by_block else 9) + "|",
    ]
    for comparison, adjusted in zip(comparisons, holm, strict=True):
        c = comparison.stats
        mdd = "—" if c["mdd"] is None else f"{100 * c['mdd']:.1f}"
        blocks = ", ".join(
            f"{block_label(k)} {round(100 * v, 1) + 0.0:+.1f}" for k, v in c.get("by_block", {}).items()
        )
        lines.append(
            f"| {comparison.condition} | {comparison.first} vs {comparison.second} | {c['n']} | {c['a_only']} | "
            f"{c['b_only']} | {100 * c['difference']:+.1f} [{100 * c['low']:+.1f}, {100 * c['high']:+.1f}] | "
            f"{c['p']:.3g} | {adjusted:.3g} | {mdd} |" + (f" {blocks} |" if by_block else "")
        )
    return [*lines, ""]


def verdict(comparison: Comparison, tasks: Sequence[str], holm: float | None = None) -> str:
    """One sentence, from the numbers: did AAC beat the best fixed h, relative to the interval? With its
    Holm-adjusted p over the comparison table, the p a claim may quote."""
    condition, best, c = comparison.condition, comparison.second, comparison.stats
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
        f"{diff:+.1f} pp, 95% CI [{low:+.1f}, {high:+.1f}], exact McNemar p = {c['p']:.3g}"
        + ("" if holm is None else f" (Holm {holm:.3g})")
        + f"; {outcome}"
        + ("." if c["mdd"] is None else f" (the design detects about {100 * c['mdd']:.0f} pp here).")
    )


def aac_terms(a: Analysis) -> list[str]:
    """Which term set AAC's h*: the entropy rule (h_entropy) or the motion bound (xi)."""
    lines = [
        "h* = max(h_entropy, xi): the entropy elbow or the motion lower bound, whichever is longer; a tie "
        "means both gave the same h*.",
        "",
        "| condition | task | strategy | replans | mean h* | mean h_entropy | mean xi | set by xi | by entropy "
        "| tie |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (condition, task, strategy), pairs in a.records.items():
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


def cost_table(a: Analysis) -> list[str]:
    lines = [
        "| strategy | samples per replan | ms per replan (mean / median) | replans per episode "
        "| samples per episode | mean executed chunk |",
        "|---|---|---|---|---|---|",
    ]
    for s in a.strategies() + a.strategies(ablation=True):
        recs = [r for (_, _, name), pairs in a.records.items() if name == s for _, r in pairs]
        eps = [e.result for e in a.episodes if e.result.strategy == s]
        if not recs:
            continue
        ms = [r.ms for r in recs]
        lines.append(
            f"| {s} | {np.mean([r.num_samples for r in recs]):.1f} | {np.mean(ms):.1f} / {np.median(ms):.1f} | "
            f"{np.mean([r.num_replans for r in eps]):.1f} | {np.mean([r.num_samples for r in eps]):.1f} | "
            f"{np.mean([r.chunk_size for r in recs]):.1f} |"
        )
    return [*lines, ""]


def equal_compute(a: Analysis) -> list[str]:
    """Success against samples drawn per episode: what each strategy bought with its inference budget, over
    the tasks it ran (an ablation variant runs on fewer tasks: its rows are only comparable with the rows
    of the same tasks, listed first by task set)."""
    lines = [
        "| condition | tasks | strategy | samples per episode | success [95% CI] |",
        "|---|---|---|---|---|",
    ]
    for condition in a.conditions():
        rows = []
        for s in a.strategies() + a.strategies(ablation=True):
            tasks = [t for t in a.compared_tasks(condition) if a.by[(condition, t, s)]]
            eps = [e.result for t in tasks for e in a.by[(condition, t, s)]]
            avg = a.average(condition, s, tasks) if eps else None
            if avg:
                rows.append((tuple(tasks), np.mean([r.num_samples for r in eps]), s, avg))
        for tasks, samples, s, (mean, low, high) in sorted(rows, key=lambda r: (-len(r[0]), r[0], r[1])):
            lines.append(
                f"| {condition} | {', '.join(tasks)} | {s} | {samples:.0f} | "
                f"{100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] |"
            )
    return [*lines, ""]


def seed_spread(a: Analysis) -> list[str]:
    """Success per (training seed, noise seed) block on the compared tasks: what the seeds alone move. Where
    the task averages' intervals are over tasks (two blocks), each strategy's average per block follows,
    the values the protocol asks for in place of an interval over two blocks."""
    blocks = sorted({e.block.seeds for e in a.episodes})
    header = " | ".join(block_label(b) for b in blocks)
    lines = [f"| condition | task | strategy | {header} | max - min (pp) |", "|---" * (len(blocks) + 4) + "|"]
    for condition in a.conditions():
        for t in a.compared_tasks(condition):
            for s in a.strategies():
                rates = []
                for block in blocks:
                    rows = [e.result.success for e in a.by[(condition, t, s)] if e.block.seeds == block]
                    rates.append(100 * np.mean(rows) if rows else float("nan"))
                if all(np.isnan(rates)):
                    continue
                lines.append(f"| {condition} | {t} | {s} | {_spread_cells(rates)} |")
        lines += _block_average_rows(a, condition, blocks)
    return [*lines, ""]


def _spread_cells(rates: Sequence[float]) -> str:
    """A row's rate per block (— where it has none), then the largest minus the smallest."""
    cells = " | ".join("—" if np.isnan(r) else f"{r:.0f}" for r in rates)
    return f"{cells} | {np.nanmax(rates) - np.nanmin(rates):.0f}"


def _block_average_rows(a: Analysis, condition: str, blocks: Sequence[tuple[int, int]]) -> list[str]:
    """Per strategy, its task average over the compared tasks within each block (one decimal), where that
    average's interval is over tasks rather than blocks (`vla.report.blocks.average_interval_kind`)."""
    tasks = a.compared_tasks(condition)
    if not tasks or average_interval_kind(a, condition, tasks) == "blocks":
        return []
    out = []
    for s in a.strategies():
        values = block_values(a, condition, s, tasks)
        rates = [100 * values[b] if b in values else float("nan") for b in blocks]
        if not all(np.isnan(rates)):
            cells = " | ".join("—" if np.isnan(r) else f"{r:.1f}" for r in rates)
            spread = np.nanmax(rates) - np.nanmin(rates)
            out.append(
                f"| {condition} | **average of the {len(tasks)} compared tasks** | {s} | {cells} | {spread:.1f} |"
            )
    return out


def ablation_table(a: Analysis, names: Sequence[str]) -> list[str]:
    """AAC variants with the main AAC on the initial states they all have (`Analysis.shared_keys`): the
    variants may run on fewer states per block than the main AAC, whose row is restricted to theirs."""
    lines = []
    variants = [n for n in names if n != a.aac]
    for condition in a.conditions():
        tasks = [t for t in a.tasks(condition) if any(a.by[(condition, t, v)] for v in variants)]
        if not tasks:
            continue
        shared = a.shared_keys(condition, tasks, names)
        blocks = sorted({k[1:3] for k in shared})
        lines += [
            f"Condition `{condition}`, blocks (training seed, noise seed) {blocks}: every row on the "
            f"{len(shared)} initial states that all rows have{_left_out(a, condition, tasks, names, shared)}.",
            "",
            "| variant | " + " | ".join(tasks) + " | average [95% CI] | ms per replan | samples per episode "
            "| mean h* | h* set by xi alone |",
            "|---" * (len(tasks) + 6) + "|",
        ]
        lines += [row for name in names if (row := _ablation_row(a, condition, tasks, name, shared))]
        lines.append("")
    return lines


def _left_out(a: Analysis, condition: str, tasks: Sequence[str], names: Sequence[str], shared: set) -> str:
    """What restricting to the shared states left out, per row that ran more."""
    ran = {n: {e.key for t in tasks for e in a.by[(condition, t, n)]} for n in names}
    more = [f"{k} of {n}'s {len(ran[n])}" for n in names if (k := len(ran[n] - shared))]
    return "" if not more else f" (left out: {', '.join(more)})"


def _ablation_row(a: Analysis, condition: str, tasks: Sequence[str], name: str, shared: set) -> str | None:
    rows = {t: [e for e in a.by[(condition, t, name)] if e.key in shared] for t in tasks}
    present = [r for r in rows.values() if r]
    if not present:
        return None
    mean, low, high = a.average(condition, name, tasks, keys=shared)
    episodes = {(e.block.seeds, t, e.result.episode) for t, r in rows.items() for e in r}
    recs = [
        r for t in tasks for b, r in a.records[(condition, t, name)] if (b.seeds, t, r.episode) in episodes
    ]
    samples = np.mean([e.result.num_samples for r in present for e in r])
    xi = bound_shares(recs)[0] if recs else float("nan")
    ms = np.mean([r.ms for r in recs]) if recs else float("nan")
    size = np.mean([r.chunk_size for r in recs]) if recs else float("nan")
    cells = [_cell(r) if r else "—" for r in rows.values()]
    return (
        f"| {name} | " + " | ".join(cells) + f" | {100 * mean:.1f} [{100 * low:.0f}, {100 * high:.0f}] | "
        f"{ms:.1f} | {samples:.0f} | {size:.1f} | {100 * xi:.0f}% |"
    )
