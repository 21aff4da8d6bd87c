"""Rollout caps against episode lengths, in the steps a cap counts: a LIBERO episode's recorded length
leaves out the 10 wait steps its suite's cap counts (`cap_steps`). Whether pilot successes fit a cap
(`check_caps`), the cap they suggest (`suggest_caps`), and whether a success ended in the last 10% of its
cap (`near_cap`). Pure functions of episode results; vla.protocol applies them to a grid's records."""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence

from vla.envs.libero_tasks import WAIT_STEPS, is_libero
from vla.types import EpisodeResult


def check_caps(
    pilot: Sequence[EpisodeResult], caps: Mapping[str, int], factor: float = 2.0, strict: bool = True
) -> dict[str, dict]:
    """Per task: the pilots' successful lengths (in the steps the cap counts, `cap_steps`) against its
    cap. Raises, naming every task whose cap is
    below `factor` x the median successful length or not above the longest pilot success; `strict=False`
    (caps that are the task's own, not fitted: LIBERO's) only reports, with the successes near the cap."""
    report, problems = {}, []
    for task in sorted({r.task for r in pilot}):
        lengths = [cap_steps(r) for r in pilot if r.task == task and r.success and not r.error]
        if task not in caps:
            problems.append(f"{task}: no rollout cap (horizons.{task})")
            continue
        if not lengths:
            if strict:  # a fixed cap needs no pilot success; a fitted one is fitted to them
                problems.append(f"{task}: no pilot success to set its cap from")
            continue
        median, longest, cap = statistics.median(lengths), max(lengths), caps[task]
        report[task] = {"cap": cap, "median_success_length": median, "longest_success": longest}
        if not strict:
            report[task]["near_cap"] = sum(near_cap(n, cap) for n in lengths)
        elif cap < factor * median or cap <= longest:
            problems.append(
                f"{task}: cap {cap} is below {factor:g} x the pilots' median successful length {median:g} "
                f"or not above their longest success {longest} (needs >= {max(factor * median, longest + 1):g})"
            )
    if problems:
        raise ValueError("rollout caps do not fit the pilot episodes:\n  " + "\n  ".join(problems))
    return report


def suggest_caps(pilot: Sequence[EpisodeResult], factor: float = 2.0, margin: float = 1.2) -> dict[str, int]:
    """Per task, the smallest cap `check_caps` accepts with room: max(factor x the median successful
    length, margin x the longest success), rounded up to 10 steps. Failures run to the cap, so a cap
    far above every success only costs time."""
    out = {}
    for task in sorted({r.task for r in pilot}):
        lengths = [cap_steps(r) for r in pilot if r.task == task and r.success and not r.error]
        if lengths:
            need = max(factor * statistics.median(lengths), margin * max(lengths), max(lengths) + 1)
            out[task] = int(-(-need // 10) * 10)
    return out


CENSORED_SHARE = 0.10  # a success in the last 10% of its cap: the cap may have cut longer ones off


def wait_steps(task: str) -> int:
    """The steps an episode of `task` runs before its recorded `length` starts counting: LIBERO's settle
    steps (`WAIT_STEPS` of the dummy action), which its cap counts (a failure stops at length 210 of a cap
    of 220); none on robosuite, whose recorded length is the whole episode (a failure stops at the cap)."""
    return WAIT_STEPS if is_libero(task) else 0


def cap_steps(result: EpisodeResult) -> int:
    """An episode's length in the steps its cap counts: the recorded length plus the task's wait steps."""
    return int(result.length) + wait_steps(result.task)


def near_cap(steps: int, cap: int, share: float = CENSORED_SHARE) -> bool:
    """Whether an episode of `steps` steps, counted as its cap counts them (`cap_steps`), ended in the last
    `share` of its cap: with LIBERO's caps of 220 / 280 / 300 / 520, the last 22 / 28 / 30 / 52 steps."""
    return steps > (1.0 - share) * cap
