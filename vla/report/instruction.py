"""Does the policy read its instruction? The same states run once with each task's own instruction and once
with another task's (`perturbation.instruction_shift`, the `wrong_instruction` condition of grid=libero4),
paired episode by episode. A policy that ignores its words succeeds as often with the wrong ones; one that
reads them fails where the wrong goal differs from the right one.

Per suite: the success with the right and with the wrong instruction, the paired difference with an exact
McNemar p over the episodes (pairs are not independent across a task's states, so the sign-flip over the
task means is the test that counts), and each task's rates.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

from vla.eval.benchmark_records import Episode
from vla.eval.stats import mcnemar_exact, wilson_interval
from vla.eval.task_stats import sign_flip_test

RIGHT, WRONG = "nominal", "wrong_instruction"


@dataclass
class InstructionRow:
    """One suite (or one task): successes of the paired episodes under each instruction."""

    name: str
    pairs: int
    right: int  # successes with the task's own instruction
    wrong: int  # successes with the other task's, on the same states
    only_right: int  # pairs that succeed with the right instruction only
    only_wrong: int
    tasks: dict[str, InstructionRow] = field(default_factory=dict)
    seeds: dict[int, InstructionRow] = field(default_factory=dict)  # per training seed
    task_p: float | None = None  # the sign-flip over the task means of (right - wrong)

    @property
    def difference_pp(self) -> float:
        return 100.0 * (self.right - self.wrong) / self.pairs

    @property
    def pair_p(self) -> float:
        return mcnemar_exact(self.only_right, self.only_wrong)


def instruction_parts(grid: dict, wrong: str = WRONG) -> list[str]:
    """The parts of a grid (its grid.json) that run the wrong-instruction condition."""
    parts = [name for name, part in grid.get("parts", {}).items() if wrong in part.get("conditions", [])]
    if not parts:
        raise ValueError(
            f"the grid has no part with the {wrong!r} condition: {sorted(grid.get('parts', {}))}"
        )
    return parts


def suite_of(task: str) -> str:
    return task.rsplit("-", 1)[0]


def instruction_check(
    episodes: Sequence[Episode], strategy: str | None = None, right: str = RIGHT, wrong: str = WRONG
) -> list[InstructionRow]:
    """Per suite, the episodes of `strategy` (the only one run, when None) under the `right` and `wrong`
    conditions, paired on (training seed, noise seed, task, initial state). An episode without its pair,
    or one that errored, is left out of both sides."""
    chosen = [e for e in episodes if e.block.condition in (right, wrong)]
    names = sorted({e.result.strategy for e in chosen})
    if strategy is None:
        if len(names) != 1:
            raise ValueError(f"instruction_check: name one strategy of {names}, got strategy=None")
        strategy = names[0]
    if strategy not in names:
        raise ValueError(
            f"instruction_check: strategy {strategy!r} has no episodes under {right!r} / {wrong!r}"
        )
    sides: dict[tuple, dict[str, bool]] = defaultdict(dict)
    for e in chosen:
        if e.result.strategy == strategy and not e.result.error:
            key = (e.block.part, *e.block.seeds, e.result.task, int(e.result.seed))
            sides[key][e.block.condition] = bool(e.result.success)
    pairs = {k: v for k, v in sides.items() if len(v) == 2}
    if not pairs:
        raise ValueError(
            f"instruction_check: no episode of {strategy!r} ran under both {right!r} and {wrong!r}"
        )
    by_task: dict[str, list[tuple[bool, bool]]] = defaultdict(list)
    by_seed: dict[tuple[str, int], list[tuple[bool, bool]]] = defaultdict(list)
    for (_, train_seed, _, task, _), v in sorted(pairs.items()):
        by_task[task].append((v[right], v[wrong]))
        by_seed[(suite_of(task), train_seed)].append((v[right], v[wrong]))
    rows: dict[str, InstructionRow] = {}
    for task, outcomes in by_task.items():
        suite = rows.setdefault(suite_of(task), InstructionRow(suite_of(task), 0, 0, 0, 0, 0))
        row = _row(task, outcomes)
        suite.tasks[task] = row
        for name in ("pairs", "right", "wrong", "only_right", "only_wrong"):
            setattr(suite, name, getattr(suite, name) + getattr(row, name))
    for (suite, train_seed), outcomes in sorted(by_seed.items()):
        rows[suite].seeds[train_seed] = _row(f"{suite} seed {train_seed}", outcomes)
    for suite in rows.values():
        if len(suite.tasks) > 1:
            suite.task_p = sign_flip_test([t.difference_pp for t in suite.tasks.values()])[0]
    return [rows[s] for s in sorted(rows)]


def _row(name: str, outcomes: list[tuple[bool, bool]]) -> InstructionRow:
    return InstructionRow(
        name,
        len(outcomes),
        sum(r for r, _ in outcomes),
        sum(w for _, w in outcomes),
        sum(r and not w for r, w in outcomes),
        sum(w and not r for r, w in outcomes),
    )


def _rate(successes: int, trials: int) -> str:
    low, high = wilson_interval(successes, trials)
    return f"{100 * successes / trials:.0f}% [{100 * low:.0f}, {100 * high:.0f}]"


def instruction_markdown(rows: Sequence[InstructionRow], per_task: bool = True) -> str:
    """The suite table (and, with `per_task`, each task's rates) as markdown."""
    lines = [
        "| suite | pairs | right instruction | wrong instruction | right - wrong, pp | p (tasks, sign-flip) "
        "| p (pairs, McNemar) | by training seed (right / wrong) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in rows:
        task_p = "" if s.task_p is None else f"{s.task_p:.3g}"
        by_seed = "; ".join(f"{k}: {r.right}/{r.pairs}, {r.wrong}/{r.pairs}" for k, r in s.seeds.items())
        lines.append(
            f"| {s.name} | {s.pairs} | {_rate(s.right, s.pairs)} | {_rate(s.wrong, s.pairs)} "
            f"| {s.difference_pp:+.1f} | {task_p} | {s.pair_p:.3g} | {by_seed} |"
        )
    if per_task:
        lines += ["", "| task | pairs | right | wrong |", "|---|---|---|---|"]
        for s in rows:
            for t in s.tasks.values():
                lines.append(f"| {t.name} | {t.pairs} | {t.right}/{t.pairs} | {t.wrong}/{t.pairs} |")
    return "\n".join(lines)
