"""The words above a report's tables that depend on the run: how an interval was drawn (over seed blocks,
tasks or episodes), what a registered test's unit and cells are, whether the seed blocks share their
initial states, and what a registration does with a success near the cap. Text only: the numbers and the
choices they describe are computed elsewhere (vla.report.analysis, vla.report.hypotheses)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from vla.eval.task_stats import EXACT_SIGN_FLIP_MAX, TASK_BOOTSTRAP_DRAWS

# what an average's or a difference's interval resamples, by `vla.report.blocks.interval_kind`
RESAMPLES = {
    "blocks": "a 95% bootstrap interval that resamples seed blocks (training seed x noise seed) and then "
    "episodes within them (one draw of blocks for all tasks when they share them)",
    "tasks": f"a 95% bootstrap interval over tasks, stratified by suite ({TASK_BOOTSTRAP_DRAWS} draws): "
    "with two seed blocks an interval over them is about the range of their two means, so each block's "
    "value is given instead (the seed-block table)",
    "episodes": "a 95% bootstrap interval that resamples episodes within each of its two seed blocks (each "
    "block's value is in the seed-block table)",
}


def success_note(kind: str) -> str:
    """The success table's note, for the interval its average row has (`vla.report.blocks.interval_kind`)."""
    return (
        "%, Wilson 95% interval per cell (n paired episodes per cell in the header); the average over "
        f"the tasks where a comparison is made, with {RESAMPLES[kind]}. "
        "The best of each task, and of the average, in bold."
    )


def comparison_note(kinds: Sequence[str]) -> str:
    """The AAC comparison table's note, for the intervals its rows have."""
    if set(kinds) <= {"blocks"}:
        interval = "the seed-block bootstrap interval"
        reach = "the interval (over seed blocks) a little more widely."
    else:
        interval = f"{RESAMPLES['tasks']}; each seed block's own difference in the last column"
        reach = "the interval, over tasks, for tasks like these."
    return (
        "Pooled over the tasks where a comparison is made. First the best fixed h of that condition "
        "(chosen on these same episodes, which favours it), then h = 16, then the rest. Difference = "
        f"first minus second, task-averaged, with {interval}. Holm's correction "
        "runs over every test in this table. MDD: the smallest difference this many pairs detects "
        "(alpha 0.05, power 0.8) at the observed discordant rate. The counts, McNemar p and MDD pool the "
        "pairs of all compared tasks, the difference averages over tasks (the same when one task is "
        "compared). McNemar treats pairs as independent given the policy; pairs of one training seed "
        f"share its weights, so p speaks for these trained policies, {reach}"
    )


CELL_NAMES = {"task": "(task, condition)", "task_seed": "(task, training seed)"}


def primary_note(
    registration: str, seed_set: str, cells: int, unit: str, specs: Sequence[Mapping], equal_pairs: int | None
) -> str:
    """The registered tests' note: what their statistic averages in their unit (the grid's
    `unit_of_inference`), and the per-cell tests below it."""
    kinds = sorted({CELL_NAMES[s.get("cells", "task")] for s in specs}) or [CELL_NAMES["task"]]
    named = " or ".join(kinds)
    head = f"The tests named before the run ({registration}), on the cells of the {seed_set} seed set only. "
    if unit == "task":
        body = (
            "Unit of inference: the task. Each task's paired differences (its states, training seeds and "
            "conditions) are averaged first; the statistic is the mean over tasks, each weighing the same, "
            f"with a bootstrap over tasks stratified by suite ({TASK_BOOTSTRAP_DRAWS} draws) and a sign-flip "
            f"test over the task means (exact up to {EXACT_SIGN_FLIP_MAX} tasks, else Monte Carlo). "
        )
    else:
        pooled = (
            f" With {equal_pairs} pairs in every cell this equals an exact McNemar test on the pooled table: "
            "it treats every pair as a new task, so it speaks for these tasks and states; the task-level "
            "line after the table (not registered) speaks for tasks like them."
            if equal_pairs
            else ""
        )
        twice = " or training seeds" if any(s.get("cells") == "task_seed" for s in specs) else ""
        body = (
            f"Unit of inference: the pair (as registered). Averaged over cells: the mean over {named} "
            f"cells of each cell's paired difference, each cell weighing the same (a task with two conditions{twice} "
            "counts twice), a bootstrap interval that resamples pairs within cells (not seed "
            "blocks: narrower than the per-cell intervals), and the stratified sign-flip test (signs "
            f"flipped within each cell).{pooled} "
        )
    return (
        head + body + "Per cell: its bootstrap interval and exact McNemar, and Holm's correction over the "
        f"{cells} distinct per-cell tests of all the registered tests (a cell two tests compare against the "
        "same arm counts once): the p a per-cell claim may quote, since only the cell means were registered."
    )


RESTATED_NOTE = (
    "The same tests restated, secondary (not registered): in the other unit of inference (the task-level "
    "line: each task's paired differences averaged first, the mean over tasks, a bootstrap over tasks "
    "stratified by suite and a sign-flip over the task means; or the pooled per-pair line), and over each "
    "suite's tasks, with Holm's correction over the per-suite lines."
)


def seed_note(shared_states: bool) -> str:
    """What a seed block shares: its own initial states, or the same states as every other block."""
    if shared_states:
        return (
            "Every block ran the same initial states (the same states per task under every training and "
            "noise seed), so the blocks are paired on those states, not independent samples of states: a "
            "column differs from another by the policy's noise and (across T) the trained weights."
        )
    return (
        "Each block has its own initial states, so a column differs from another by the policy's noise, "
        "the states and (across T) the trained weights."
    )


def near_cap_note(share: float, fixed_caps: bool) -> str:
    """The near-cap table's note: its window, and what a registration does with a pilot success there."""
    refuses = (
        "the caps here are the benchmark's own (the grid's `fixed_caps`), so `register=true` reported the "
        "pilot's and registered, and these counts are what the protocol asks"
        if fixed_caps
        else "`register=true` refuses a pilot with one (`vla.protocol.check_uncensored`)"
    )
    return (
        f"Successes in the last {share:.0%} of the rollout cap they ran under, out of each strategy's successes "
        "(the cap: the grid's `horizons` with the part's over them; lengths in the steps the cap counts, a "
        "LIBERO episode's 10 wait steps included). Successes there say the cap may cut longer ones off, and "
        f"a cut-off success is counted as a failure, against the slower strategies; {refuses}."
    )
