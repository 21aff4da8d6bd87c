"""Inference over tasks (../shared/docs/benchmark-protocol.md, "The unit of inference is the task"): a
sign-flip test over task means and a bootstrap over tasks within strata (suites). For a claim across tasks,
each task's paired differences are averaged first; resampling pairs instead treats every state as a new
task."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vla.eval.stats import _percentiles

EXACT_SIGN_FLIP_MAX = 20  # up to 2^20 sign patterns are enumerated; more tasks: a seeded Monte Carlo
SIGN_FLIP_DRAWS = 100_000  # Monte Carlo draws of sign patterns beyond EXACT_SIGN_FLIP_MAX tasks
TASK_BOOTSTRAP_DRAWS = 10_000


def _task_values(values: Sequence[float], name: str) -> np.ndarray:
    """`values` as a flat finite float array with at least one entry, else a ValueError naming `name`."""
    out = np.asarray(values, dtype=np.float64)
    if out.ndim != 1 or out.size == 0:
        raise ValueError(f"{name} must be a non-empty flat sequence of task values, got shape {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} has non-finite values: {out.tolist()}")
    return out


def sign_flip_test(
    values: Sequence[float],
    max_exact: int = EXACT_SIGN_FLIP_MAX,
    num_resamples: int = SIGN_FLIP_DRAWS,
    seed: int = 0,
) -> tuple[float, str]:
    """Two-sided p of the mean of `values` (one paired difference per task, its states and seeds averaged
    first) under H0 that each task's difference is symmetric about 0: every sign pattern of the n values is
    equally likely. Exact over all 2^n patterns for n <= `max_exact`, else a seeded Monte Carlo over
    `num_resamples` patterns ((1 + hits) / (1 + draws)). Returns (p, how it was computed). Sums that tie
    with the observed one up to rounding count as at least as extreme, since task means come from several
    code paths."""
    x = _task_values(values, "sign_flip_test values")
    if num_resamples < 1:
        raise ValueError(f"num_resamples must be >= 1, got {num_resamples}")
    n, observed = x.size, abs(float(x.sum()))
    tol = 1e-9 * max(1.0, float(np.abs(x).sum()))
    if n <= max_exact:
        hits = 0
        for chunk in _sign_patterns(n):
            hits += int(np.count_nonzero(np.abs(chunk @ x) >= observed - tol))
        return min(1.0, hits / 2**n), f"exact over all {2**n} sign patterns of {n} task means"
    signs = np.random.default_rng(seed).choice((-1.0, 1.0), size=(num_resamples, n))
    hits = int(np.count_nonzero(np.abs(signs @ x) >= observed - tol))
    p = (1 + hits) / (1 + num_resamples)
    return p, f"Monte Carlo over {num_resamples} sign patterns of {n} task means (seed {seed})"


def _sign_patterns(n: int, chunk_bits: int = 16):
    """Every ±1 vector of length n, as [patterns, n] arrays of at most 2^chunk_bits rows each."""
    low = min(n, chunk_bits)
    bits = (np.arange(2**low)[:, None] >> np.arange(low)) & 1
    head = 1.0 - 2.0 * bits  # the first `low` signs, every combination
    for rest in range(2 ** (n - low)):
        tail = 1.0 - 2.0 * ((rest >> np.arange(n - low)) & 1)
        yield np.hstack([head, np.broadcast_to(tail, (head.shape[0], n - low))])


def task_bootstrap_draws(
    values: Sequence[float],
    strata: Sequence[str] | None = None,
    num_resamples: int = TASK_BOOTSTRAP_DRAWS,
    seed: int = 0,
    weigh_strata: bool = False,
) -> np.ndarray:
    """Resampled means of per-task `values`: each draw resamples the tasks of every stratum (a suite) with
    replacement within that stratum, so each suite keeps its number of tasks. The statistic is the mean over
    all drawn tasks (every task weighing the same), or with `weigh_strata` the mean of the strata's means
    (every suite weighing the same, as a suite table's all-suites row)."""
    x = _task_values(values, "task_bootstrap values")
    labels = ["all"] * x.size if strata is None else list(strata)
    if len(labels) != x.size:
        raise ValueError(f"strata must name one stratum per task value: {len(labels)} for {x.size} values")
    if num_resamples < 1:
        raise ValueError(f"num_resamples must be >= 1, got {num_resamples}")
    rng = np.random.default_rng(seed)
    sums, means = np.zeros(num_resamples), []
    for label in dict.fromkeys(labels):
        members = x[[i for i, s in enumerate(labels) if s == label]]
        drawn = members[rng.integers(0, members.size, size=(num_resamples, members.size))]
        sums += drawn.sum(axis=1)
        means.append(drawn.mean(axis=1))
    return np.mean(means, axis=0) if weigh_strata else sums / x.size


def task_bootstrap_ci(
    values: Sequence[float],
    strata: Sequence[str] | None = None,
    num_resamples: int = TASK_BOOTSTRAP_DRAWS,
    seed: int = 0,
    level: float = 0.95,
    weigh_strata: bool = False,
) -> tuple[float, float]:
    """Percentile interval of a mean over tasks from a bootstrap over tasks, stratified by `strata`
    (`task_bootstrap_draws`): what the mean would be over other tasks like these, the interval a claim
    across tasks needs. Tasks differ more than a seed or a state moves them, so it is wider than one that
    resamples pairs."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    return _percentiles(task_bootstrap_draws(values, strata, num_resamples, seed, weigh_strata), level)
