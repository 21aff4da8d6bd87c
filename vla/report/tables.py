"""Markdown tables: one renderer per table, each fed numbers computed elsewhere (vla.eval.stats,
vla.report.analysis). Nothing here computes a statistic."""

from __future__ import annotations

from vla.eval.stats import holm_bonferroni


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
