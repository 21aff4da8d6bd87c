"""What a run was, beside what it found: its registered primary tests, its grid against the reference
grid, and the machine measurements. Renderers only, like vla.report.tables."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping, Sequence

from vla.report.hypotheses import cell_label


def _headline(r) -> str:
    """What a registered test's statistic averages: its cells (pair unit) or its tasks (task unit)."""
    return f"mean of {r.tasks} tasks" if r.unit == "task" else f"mean of {len(r.cells)} cells"


def primary_table(results) -> list[str]:
    """The registered primary tests (`hypotheses.primary_results`): the statistic in its registered unit
    (over cells or over tasks), then per cell with its Holm-adjusted p (`hypotheses.holm_over_cells`)."""
    lines = [
        "| test | comparison | cell | pairs | difference, pp [95% CI] | p | Holm p (per-cell tests) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        if not r.pairs:
            lines.append(
                f"| **{r.name}** | {r.comparison} | no tabled cell ran both arms | 0 | not run | — | — |"
            )
            continue
        lines.append(
            f"| **{r.name}** | {r.comparison} | {_headline(r)} | {r.pairs} | {100 * r.difference:+.1f} "
            f"[{100 * r.low:+.1f}, {100 * r.high:+.1f}] | {r.p:.3g} ({r.test}) | — |"
        )
        for c in r.cells:
            lines.append(
                f"| {r.name} | vs {c['second']} | {cell_label(c)} | {c['pairs']} | "
                f"{100 * c['difference']:+.1f} [{100 * c['low']:+.1f}, {100 * c['high']:+.1f}] | {c['p']:.3g} (exact McNemar) "
                f"| {c['p_holm']:.3g} |"
            )
    return [*lines, ""]


def restated_table(lines_: Sequence) -> list[str]:
    """The registered tests restated (`hypotheses.alternate_results` and `suite_results`): in the unit
    they were not registered in, and per suite with Holm over that family. Secondary lines."""
    if not lines_:
        return []
    lines = [
        "| test | line | comparison | tasks | pairs | difference, pp [95% CI] | p | Holm p |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in lines_:
        holm = "—" if r.p_holm is None else f"{r.p_holm:.3g}"
        lines.append(
            f"| {r.name} | {r.label} | {r.comparison} | {r.tasks} | {r.pairs} | {100 * r.difference:+.1f} "
            f"[{100 * r.low:+.1f}, {100 * r.high:+.1f}] | {r.p:.3g} ({r.test}) | {holm} |"
        )
    methods = list(dict.fromkeys(r.method for r in lines_ if r.method))
    if methods:
        lines += ["", f"Task-level p: {'; '.join(methods)}."]
    return [*lines, ""]


def cells_table(cells: list[dict]) -> list[str]:
    """Per cell (task, condition, and training seed where the registered cells split by it): its head,
    pairs and base success at h = 16, whether that lies in the band (`analysis.base_success`), and how
    many cells lie outside it."""
    seeded = any("train_seed" in c for c in cells)
    lines = [
        f"| task | condition |{' training seed |' if seeded else ''} head | pairs | success at h = 16 | in 50-90% |",
        "|---" * (7 if seeded else 6) + "|",
    ]
    for c in cells:
        rate = c["base_success_h16"]
        inside = "—" if c["in_band"] is None else ("yes" if c["in_band"] else "**no**")
        shown = "—" if rate is None else f"{100 * rate:.1f}%"
        seed = f" T{c['train_seed']} |" if seeded else ""
        lines.append(
            f"| {c['task']} | {c['condition']} |{seed} {c['head'] or '—'} | {c['pairs']} | {shown} | {inside} |"
        )
    judged = [c for c in cells if c["in_band"] is not None]
    outside = [c for c in judged if not c["in_band"]]
    if judged:
        lines += ["", f"{len(outside)} of the {len(judged)} cells lie outside the 50-90% band."]
    return [*lines, ""]


def performance_tables(perf: dict) -> list[str]:
    """The benchmark's measurements (`sources.read_performance`) as tables."""
    if not perf:
        return []
    lines = ["## Performance", ""]
    if "machine" in perf:
        lines += [f"Measured on: {perf['machine']}, after the rollouts, one benchmark at a time.", ""]
    if "bench_envs" in perf:
        data = perf["bench_envs"]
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
    if "bench_train" in perf:
        lines += ["Training throughput (scripts/bench_train.py):", "", "| measure | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in perf["bench_train"].items()]
        lines.append("")
    if "bench_inference" in perf:
        data = perf["bench_inference"]
        lines += [
            f"ms per replan of the benchmark policy against N (device {data['device']}, batch of one env):",
            "",
            "| N | " + " | ".join(map(str, data["samples"])) + " |",
            "|---" * (len(data["samples"]) + 1) + "|",
            "| ms | " + " | ".join(f"{t:.2f}" for t in data["ms_per_replan"]) + " |",
            "",
        ]
    return lines


def planned_cells(parts: Iterable[dict], ablation_groups: Iterable[str] = ()) -> dict:
    """(condition, task) -> [paired episodes per strategy, strategy groups] that `parts` plan there; the
    ablation parts are left out (they are tabled on their own)."""
    ablation_groups = set(ablation_groups)
    out: dict = defaultdict(lambda: [0, set()])
    for p in parts:
        if all(g in ablation_groups for g in p["strategies"]):
            continue
        for c in p["conditions"]:
            for t in p["tasks"]:
                out[(c, t)][0] += len(p["train_seeds"]) * len(p["noise_seeds"]) * p["episodes"]
                out[(c, t)][1] |= set(p["strategies"])
    return dict(out)


def shortfall(planned: dict, actual: dict | None) -> list[str]:
    """The cells that delivered fewer paired episodes than planned, as 'condition/task: run of planned'."""
    actual = actual or {}
    return [
        f"{c}/{t}: {actual.get((c, t), 0)} of {n}"
        for (c, t), (n, _) in sorted(planned.items())
        if actual.get((c, t), 0) < n
    ]


def policies_line(grid: Mapping, experiment: str, capital: bool = False) -> str:
    """Which policies the design evaluates: the grid's one experiment, or a policy per task group."""
    policies = grid.get("policies") or {}
    word = "P" if capital else "p"
    if not policies:
        return f"{word}olicy `experiment={experiment}`"
    if not grid.get("policy_tasks"):  # a policy per task, each the grid's experiment with its overrides
        extra = [f"{name}: {' '.join(args)}" for name, args in policies.items() if args]
        more = f"; overrides: {', '.join(extra)}" if extra else ""
        return f"{word}olicy per task `experiment={experiment}`{more}"
    named = [f"`{name}` ({' '.join(args) or 'the grid experiment'})" for name, args in policies.items()]
    return f"{word}olicies " + ", ".join(named)


def grid_table(grid: dict, actual: dict | None = None, reported: Iterable[str] | None = None) -> list[str]:
    """What this run evaluated per (condition, task) cell, against the reference grid (grid.json's
    `reference_parts`): what it left out. `grid`: the run's grid.json; `reported`: the parts the report
    tables (default: all), whose plan the delivered episodes in `actual` are held against."""
    lines = [
        "## The grid",
        "",
        f"{policies_line(grid, grid['experiment'], capital=True)}, trained once per training seed.",
        "",
    ]
    reported = list(grid["parts"]) if reported is None else list(reported)
    for name, p in grid["parts"].items():
        lines.append(
            f"- part `{name}`{' (tabled below)' if name in reported else ''}: {', '.join(p['strategies'])} "
            f"on {', '.join(p['tasks'])} under {', '.join(p['conditions'])}; training seeds "
            f"{p['train_seeds']} x noise seeds {p['noise_seeds']} x {p['episodes']} initial states"
        )
    lines.append("")
    ablation_groups = grid.get("ablation_groups", [])
    here = planned_cells([grid["parts"][n] for n in reported], ablation_groups)
    reference = grid.get("reference_parts")
    wanted = planned_cells(reference.values(), ablation_groups) if reference else {}
    lines += [
        "| condition | task | paired episodes per strategy: planned | run | in the full grid "
        "| strategy groups left out |",
        "|---|---|---|---|---|---|",
    ]
    for c, t in sorted(set(here) | set(wanted)):
        n, groups = here.get((c, t), (0, set()))
        ran = (actual or {}).get((c, t), 0)
        m, full_groups = wanted.get((c, t), (0, set()))
        missing = sorted(g for g in full_groups if g not in groups)
        lines.append(
            f"| {c} | {t} | {n or '— (not run)'} | {ran or '—'} | {m or '—'} | {', '.join(missing) or '—'} |"
        )
    return [*lines, ""]


def _rate_table(
    title: str,
    label: str,
    rows: Sequence[str],
    columns: Sequence[str],
    rate: Callable[[str, str], float | None],
    headers: Sequence[str] | None = None,
    bold: Callable[[str], str | None] | None = None,
    tail: tuple[str, Callable[[str], str]] | None = None,
) -> list[str]:
    """A table of success % (row x column, "—" where none), the column `bold(row)` names in bold, and an
    optional last column (`tail`: its header and its cell per row)."""
    headers = [*(headers or columns), *([tail[0]] if tail else [])]
    lines = [title, "", f"| {label} | " + " | ".join(headers) + " |", "|---" * (len(headers) + 1) + "|"]
    for row in rows:
        pick = bold(row) if bold else None
        cells = []
        for column in columns:
            r = rate(row, column)
            text = "—" if r is None else f"{100 * r:.0f}"
            cells.append(f"**{text}**" if column == pick else text)
        lines.append(f"| {row} | " + " | ".join([*cells, *([tail[1](row)] if tail else [])]) + " |")
    return [*lines, ""]


def _strategy_rates(
    rates: dict[str, float],
) -> tuple[list[str], list[str], Callable[[str, str], float | None]]:
    """Rows, columns and lookup of a {"<row>/<strategy>": rate} map."""
    strategies = list(dict.fromkeys(k.split("/", 1)[1] for k in rates))
    rows = sorted({k.split("/", 1)[0] for k in rates})
    return rows, strategies, lambda row, s: rates.get(f"{row}/{s}")


def _checkpoint_rates(sweep: dict[str, dict[str, float]]) -> tuple[list[str], list[str], Callable]:
    """Rows, columns and lookup of a {checkpoint: {row: rate}} map."""
    rows = sorted({r for rates in sweep.values() for r in rates})
    return rows, sorted(sweep), lambda row, c: sweep[c].get(row)


def _pooled_tables(evidence: dict) -> list[str]:
    """The pooled success of each policy that serves several tasks (what its choices rest on): per
    checkpoint at h = 16, and per strategy on the pilot part."""
    lines = []
    sweep = evidence.get("pooled_checkpoint_rates") or {}
    if sweep:
        rows, checkpoints, rate = _checkpoint_rates(sweep)
        title = "Pooled over each policy's tasks, success % at h = 16 per checkpoint:"
        headers = [c.removesuffix(".ckpt") for c in checkpoints]
        lines += _rate_table(title, "policy", rows, checkpoints, rate, headers)
    rates = evidence.get("pooled_pilot_rates") or {}
    if rates:
        title = "Pooled over each policy's tasks, pilot success % per strategy:"
        lines += _rate_table(title, "policy", *_strategy_rates(rates))
    return lines


def pilot_tables(
    chosen: dict, caps: dict | str | None = None, censored: Sequence[dict] = (), fixed_caps: bool = False
) -> list[str]:
    """What the main run took from the pilot (`vla.protocol.pilot_choices`): the checkpoint sweep at
    h = 16, the best fixed h per kept task, the AAC variant for the tuned arm, the caps check, and the
    pilot blocks whose successes reach the last 10% of their own cap (`vla.protocol.censored_pilots`;
    `fixed_caps`: the grid's caps are the benchmark's own, so registering reported them)."""
    evidence = chosen["evidence"]
    lines = []
    sweep = evidence["checkpoint_rates"]
    if sweep:
        low, high = evidence.get("band") or (0.5, 0.9)
        per = "policy's pooled tasks" if evidence.get("pooled_checkpoint_rates") else "task"
        title = (
            f"Checkpoint sweep, success at fixed h = 16 on the pilot states (chosen per {per}: the highest "
            f"within {100 * low:.0f}-{100 * high:.0f}%, in bold):"
        )
        rows, checkpoints, rate = _checkpoint_rates(sweep)
        pick = chosen["checkpoints"].get
        headers = [c.removesuffix(".ckpt") for c in checkpoints]
        tail = ("chosen", lambda t: pick(t) or "dropped")
        lines += _rate_table(title, "task", rows, checkpoints, rate, headers, pick, tail)
        lines += [f"- {t} dropped: {reason}" for t, reason in sorted(chosen["dropped"].items())]
        lines.append("")
    lines += _pooled_tables(evidence)
    rates = evidence["pilot_rates"]
    if rates:
        title = "Pilot part (the chosen checkpoints, every strategy), success %; the best fixed h per task in bold:"
        lines += _rate_table(title, "task", *_strategy_rates(rates), bold=chosen["best_fixed_h"].get)
    variants = evidence.get("variants") or {}
    for arm, variant in sorted(variants.items()):
        means = ", ".join(f"{s} {100 * r:.1f}%" for s, r in sorted(variant["rates"].items()))
        params = ", ".join(f"{k} = {v}" for k, v in variant["params"].items())
        lines += [
            f"Candidates for {arm}, task-averaged pilot success: {means}. {arm} takes "
            f"{variant['chosen']}'s {params}.",
            "",
        ]
    if isinstance(caps, dict):
        lines += _caps_table(caps)
    elif caps:
        lines += [f"Caps check: {caps}", ""]
    return [*lines, *censored_lines(censored, fixed_caps)]


def _caps_table(caps: Mapping[str, Mapping]) -> list[str]:
    """`vla.protocol.check_pilot_caps`'s report: per task its cap and the pilot's successful lengths, in the
    steps the cap counts, with the successes in its last 10% where the caps are fixed (reported, not
    fitted)."""
    near = any("near_cap" in c for c in caps.values())
    head = "| task | cap | median pilot success length | longest pilot success |"
    lines = [head + (" successes in the last 10% |" if near else ""), "|---" * (5 if near else 4) + "|"]
    for t, c in sorted(caps.items()):
        row = f"| {t} | {c['cap']} | {c['median_success_length']:g} | {c['longest_success']} |"
        lines.append(row + (f" {c.get('near_cap', '—')} |" if near else ""))
    note = "Lengths in the steps the cap counts (a LIBERO episode's 10 wait steps included)."
    return [*lines, "", note, ""]


def censored_lines(censored: Sequence[dict], fixed_caps: bool = False) -> list[str]:
    """The pilot blocks with a success in the last 10% of the cap they ran under: refused by a
    registration whose caps are fitted to the pilot; reported, and registered, where the caps are the
    benchmark's own (`fixed_caps`), since no pilot sets them."""
    if not censored:
        return []
    found = "; ".join(f"{c['task']} {c['longest_success']} of {c['cap']} ({c['block']})" for c in censored)
    head = (
        "**Censored pilot caps**: pilot successes in the last 10% of the cap they ran under (lengths in "
        f"the steps the cap counts, a LIBERO episode's 10 wait steps included): {found}. "
    )
    if fixed_caps:
        return [
            head + "The caps are the benchmark's own (the grid's `fixed_caps`), not fitted to the pilot, so "
            "`register=true` reported these and registered; the cap may still cut late successes off, "
            "which the near-cap counts of the main run show per strategy.",
            "",
        ]
    return [
        head + "The cap may have cut longer successes off, so caps fitted to these maxima fit censored "
        "ones; the pilot block's cap must be raised and the block rerun before registering (`register=true` "
        "refuses it).",
        "",
    ]
