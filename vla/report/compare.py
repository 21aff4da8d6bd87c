"""Two runs of the same initial states, compared paired: e.g. a pretrained vision tower against the same
tower with random weights (issue #15), or any two policies evaluated on one seed set. The episodes of run
A's strategy and run B's are matched by (condition, training seed, noise seed, task, initial-state seed);
a state only one run has is an error, since dropping it silently could bias the comparison. With
`shared_only`, a run that evaluated a superset of the other's states (e.g. the low-dim main run's 40 states per
block against a pixel grid's first 25 of the same blocks) is cut to the states both have, and the rows say
how many episodes each side left out."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from vla.eval.task_stats import sign_flip_test, task_bootstrap_ci
from vla.report.analysis import Analysis
from vla.report.sources import Episode, Run, load_run


def _episodes_of(run: Run, strategy: str, label: str, root: Path) -> list[Episode]:
    rows = [e for e in run.episodes if e.result.strategy == strategy]
    if not rows:
        found = sorted({e.result.strategy for e in run.episodes})
        raise ValueError(f"{root}: no episodes of strategy {strategy!r}; it has {found}")
    return [replace(e, result=replace(e.result, strategy=label)) for e in rows]


def _success_rate(a: Analysis, condition: str, tasks: list[str], strategy: str) -> float:
    rows = [e for t in tasks for e in a.by[(condition, t, strategy)]]
    return sum(e.result.success for e in rows) / len(rows)


def _check_same_design(run_a: Run, run_b: Run, roots: tuple[Path, Path], tasks: set, conditions: set) -> None:
    """Pairs are only pairs under the same caps and perturbations: the grids must agree on both."""
    grids = (run_a.grid or {}, run_b.grid or {})
    if not all(grids):
        return  # a single evaluation has no grid.json to compare
    for key, names in (("horizons", tasks), ("conditions", conditions)):
        a, b = ({n: (g.get(key) or {}).get(n) for n in sorted(names)} for g in grids)
        if a != b:
            raise ValueError(f"{roots[0]} and {roots[1]} ran with different {key}: {a} against {b}")


def compare_runs(
    root_a: str | Path,
    root_b: str | Path,
    strategy: str,
    strategy_b: str | None = None,
    labels: tuple[str, str] = ("a", "b"),
    seed_set: str | None = None,
    shared_only: bool = False,
    parts: list[str] | None = None,
) -> list[dict]:
    """One row per (condition, task) and one pooled row per condition (task = 'all', the task-averaged
    difference with a block bootstrap interval): {condition, task, a, b, pairs, a_only, b_only, rate_a,
    rate_b, difference, low, high, p} (exact McNemar on the discordant pairs). With two tasks or more the
    'all' row adds the inference over tasks (the protocol's unit): `tasks`, `task_low` / `task_high` (a
    bootstrap over the tasks' differences) and `p_tasks` (a sign-flip over them). `parts`: the grid parts to
    read in both runs (default: those a report tables, which leave out checkpoint sweeps)."""
    root_a, root_b = Path(root_a), Path(root_b)
    strategy_b = strategy_b or strategy
    names = (f"{labels[0]}:{strategy}", f"{labels[1]}:{strategy_b}")
    if names[0] == names[1]:
        raise ValueError(f"labels must differ to tell the runs apart, got {labels}")
    run_a, run_b = load_run(root_a, seed_set, parts=parts), load_run(root_b, seed_set, parts=parts)
    a_rows = _episodes_of(run_a, strategy, names[0], root_a)
    b_rows = _episodes_of(run_b, strategy_b, names[1], root_b)
    tasks, conditions = {e.result.task for e in a_rows}, {e.block.condition for e in a_rows}
    _check_same_design(run_a, run_b, (root_a, root_b), tasks, conditions)
    keys_a, keys_b = {e.key for e in a_rows}, {e.key for e in b_rows}
    shared = keys_a & keys_b
    dropped = {"dropped_a": len(keys_a - shared), "dropped_b": len(keys_b - shared)}
    if shared_only and keys_a != keys_b:
        if not shared:
            raise ValueError(f"{root_a} and {root_b} share no initial state (condition, T, N, task, seed)")
        a_rows = [e for e in a_rows if e.key in shared]
        b_rows = [e for e in b_rows if e.key in shared]
    elif keys_a != keys_b:
        only_a, only_b = sorted(keys_a - keys_b)[:5], sorted(keys_b - keys_a)[:5]
        raise ValueError(
            f"{root_a} and {root_b} did not evaluate the same initial states (condition, T, N, task, seed): "
            f"only in the first {only_a}{' ...' if len(keys_a - keys_b) > 5 else ''}, only in the second "
            f"{only_b}{' ...' if len(keys_b - keys_a) > 5 else ''}; evaluate both on one seed set, or pass "
            "shared_only (--shared-only) to pair the states both have"
        )
    merged = Analysis(Run(a_rows + b_rows, {}, {n: {"role": "main"} for n in names}, 0))
    out = []
    for condition in merged.conditions():
        tasks = merged.tasks(condition)
        per_task: list[float] = []
        for task in [*tasks, "all"]:
            pooled = tasks if task == "all" else [task]
            stats = merged.pairs(condition, *names, tasks=pooled)
            if not stats["n"]:
                continue  # every state of the cell errored in one run or the other: nothing is paired
            rate = {
                side: _success_rate(merged, condition, pooled, n)
                for side, n in zip(("rate_a", "rate_b"), names, strict=True)
            }
            over_tasks = {}
            if task != "all":
                per_task.append(stats["difference"])
            elif len(per_task) >= 2:
                low, high = task_bootstrap_ci(per_task)
                over_tasks = {
                    "tasks": len(per_task),
                    "task_low": low,
                    "task_high": high,
                    "p_tasks": sign_flip_test(per_task)[0],
                }
            out.append(
                {
                    "condition": condition,
                    "task": task,
                    "a": names[0],
                    "b": names[1],
                    "pairs": stats["n"],
                    "a_only": stats["a_only"],
                    "b_only": stats["b_only"],
                    **rate,
                    "difference": stats["difference"],
                    "low": stats["low"],
                    "high": stats["high"],
                    "p": stats["p"],
                    **over_tasks,
                    **dropped,
                }
            )
    return out


def comparison_markdown(rows: list[dict]) -> str:
    """The rows of `compare_runs` as a markdown table, in percentage points."""
    cut = {side: rows[0].get(f"dropped_{side}", 0) for side in ("a", "b")}
    scope = (
        f" (the states both runs have: {cut['a']} episodes of A and {cut['b']} of B left out)"
        if any(cut.values())
        else ""
    )
    lines = [
        f"Paired on the same initial states{scope}: {rows[0]['a']} (A) against {rows[0]['b']} (B); "
        "difference = A - B, 95% block-bootstrap interval, exact McNemar p. Task 'all' is the task-averaged "
        "difference.",
        "",
        "| condition | task | pairs | A | B | A only | B only | A - B, pp [95% CI] | p |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['task']} | {r['pairs']} | {100 * r['rate_a']:.1f}% | "
            f"{100 * r['rate_b']:.1f}% | {r['a_only']} | {r['b_only']} | {100 * r['difference']:+.1f} "
            f"[{100 * r['low']:+.1f}, {100 * r['high']:+.1f}] | {r['p']:.3g} |"
        )
    over = [r for r in rows if "p_tasks" in r]
    if over:
        lines.append("")
    for r in over:
        lines.append(
            f"Over tasks ({r['condition']}): {100 * r['difference']:+.1f} pp over {r['tasks']} tasks, "
            f"bootstrap over tasks [{100 * r['task_low']:+.1f}, {100 * r['task_high']:+.1f}], "
            f"sign-flip p = {r['p_tasks']:.3g}."
        )
    return "\n".join(lines) + "\n"
