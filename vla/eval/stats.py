"""Intervals for success rates: Wilson's score interval behaves at 0/n and n/n, unlike the normal one."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

from vla.types import EpisodeResult, ReplanRecord, TaskEvaluation


def summarize(results: Sequence[EpisodeResult]) -> dict[str, dict]:
    """Per strategy (in first-seen order): success rate with its Wilson 95% interval, lengths, samples.

    An episode whose env worker kept dying has no outcome: its pair is left out for every strategy
    (`dropped_pairs`), and `errors` counts this strategy's errored episodes."""
    kept, dropped = usable_pairs(results)
    out: dict[str, dict] = {}
    nan = float("nan")
    for name in dict.fromkeys(r.strategy for r in results):
        rows = [r for r in kept if r.strategy == name]
        wins = sum(r.success for r in rows)
        low, high = wilson_interval(wins, len(rows))
        out[name] = {
            "successes": wins,
            "episodes": len(rows),
            "success_rate": wins / len(rows) if rows else nan,
            "success_low": low,
            "success_high": high,
            "mean_length": float(np.mean([r.length for r in rows])) if rows else nan,
            "samples_per_episode": float(np.mean([r.num_samples for r in rows])) if rows else nan,
            "errors": sum(1 for r in results if r.strategy == name and r.error),
            "dropped_pairs": dropped,
        }
    return out


def task_evaluation(
    task: str, results: list[EpisodeResult], records: dict[str, list[ReplanRecord]], reference: str
) -> TaskEvaluation:
    """The summary and every strategy's paired comparison against `reference`, computed once."""
    if reference not in {r.strategy for r in results}:
        raise ValueError(
            f"reference {reference!r} has no results; strategies: {sorted({r.strategy for r in results})}"
        )
    kept, _ = usable_pairs(results)  # a pair errored in any strategy leaves every comparison, as every row
    ref = [r for r in kept if r.strategy == reference]
    comparisons = {
        n: paired_comparison([r for r in kept if r.strategy == n], ref)
        for n in dict.fromkeys(r.strategy for r in results)
        if n != reference
    }
    return TaskEvaluation(task, reference, list(results), dict(records), summarize(results), comparisons)


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    if trials <= 0:
        return (0.0, 1.0)
    if not 0 <= successes <= trials:
        raise ValueError(f"successes={successes} must lie in [0, trials={trials}]")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact at the ends, not 1 - 1e-16
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return (low, high)


# Paired comparisons -------------------------------------------------------------------------------------
# Every strategy is rolled out from the same initial-state seeds, so two strategies are compared on pairs
# of episodes: only the discordant pairs (one succeeds, the other fails) carry evidence of a difference.


def mcnemar_exact(b: int, c: int) -> float:
    """Exact two-sided McNemar p-value from the discordant counts b and c.

    Under H0 each discordant pair is a fair coin, so min(b, c) ~ Binomial(b + c, 1/2); the p-value is twice
    the smaller tail, capped at 1. Exact rather than chi-squared because evaluations have few discordant
    pairs (the chi-squared approximation is poor below ~25). Integer arithmetic: exact for any b + c."""
    for name, value in (("b", b), ("c", c)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
            raise ValueError(f"{name} must be a non-negative int, got {value!r}")
    b, c = int(b), int(c)
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(min(b, c) + 1))
    return min(1.0, tail / 2 ** (n - 1))


def usable_pairs(results: Sequence[EpisodeResult]) -> tuple[list[EpisodeResult], int]:
    """The results without the episodes that errored (an env worker kept dying: an infrastructure fault,
    not a policy failure), dropped for every strategy so that pairs stay pairs; and how many were dropped."""
    errored = {(r.task, int(r.seed)) for r in results if r.error}
    return [r for r in results if (r.task, int(r.seed)) not in errored], len(errored)


def paired_comparison(results_a: Sequence[EpisodeResult], results_b: Sequence[EpisodeResult]) -> dict:
    """Compare two strategies on the episodes they share, paired by (task, seed).

    a_only: a succeeded where b failed; b_only the converse; difference = rate_a - rate_b (equal to
    (a_only - b_only) / n_pairs); p_value: exact McNemar on (a_only, b_only). Unpaired input raises
    ValueError: dropping the unmatched episodes silently would bias the comparison. Pairs where either
    episode errored (its env worker kept dying) carry no outcome and are left out."""
    a, b = _by_pair(results_a, "results_a"), _by_pair(results_b, "results_b")
    errored = {key for side in (a, b) for key, r in side.items() if r.error}  # no outcome: not a pair
    a = {k: r for k, r in a.items() if k not in errored}
    b = {k: r for k, r in b.items() if k not in errored}
    if a.keys() != b.keys():
        only_a = sorted(a.keys() - b.keys())
        only_b = sorted(b.keys() - a.keys())
        raise ValueError(
            f"results are not paired by (task, seed): only in results_a {_fmt_keys(only_a)}, "
            f"only in results_b {_fmt_keys(only_b)}"
        )
    if not a:
        raise ValueError("paired_comparison needs at least one pair of episodes, got none")
    counts = {"both": 0, "a_only": 0, "b_only": 0, "neither": 0}
    for key, ra in a.items():
        sa, sb = bool(ra.success), bool(b[key].success)
        counts["both" if sa and sb else "a_only" if sa else "b_only" if sb else "neither"] += 1
    n = len(a)
    rate_a = (counts["both"] + counts["a_only"]) / n
    rate_b = (counts["both"] + counts["b_only"]) / n
    return {
        "n_pairs": n,
        **counts,
        "rate_a": rate_a,
        "rate_b": rate_b,
        "difference": rate_a - rate_b,
        "p_value": mcnemar_exact(counts["a_only"], counts["b_only"]),
    }


def _by_pair(results: Sequence[EpisodeResult], name: str) -> dict[tuple[str, int], EpisodeResult]:
    out: dict[tuple[str, int], EpisodeResult] = {}
    for r in results:
        key = (r.task, int(r.seed))
        if key in out:
            raise ValueError(f"{name} has two episodes with (task, seed) = {key}: pairing is ambiguous")
        out[key] = r
    return out


def _fmt_keys(keys: list[tuple[str, int]], limit: int = 10) -> str:
    if not keys:
        return "none"
    shown = ", ".join(f"{task}/seed={seed}" for task, seed in keys[:limit])
    return f"[{shown}{', ...' if len(keys) > limit else ''}] ({len(keys)})"


def holm_bonferroni(pvalues: Sequence[float]) -> list[float]:
    """Holm step-down adjusted p-values, in the input order.

    Comparing several strategies against one reference is a family of tests; Holm controls the
    family-wise error rate like Bonferroni but is uniformly more powerful. adj_(i) = max_{j<=i}
    min(1, (m - j + 1) p_(j)) over the ascending p-values p_(1) <= ... <= p_(m)."""
    p = [float(v) for v in pvalues]
    for v in p:
        if not 0.0 <= v <= 1.0:  # also rejects NaN
            raise ValueError(f"p-values must lie in [0, 1], got {v}")
    m = len(p)
    adjusted = [0.0] * m
    running = 0.0
    for rank, i in enumerate(sorted(range(m), key=lambda i: p[i])):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def bootstrap_ci(
    successes: Sequence[bool] | Sequence[Sequence[bool]],
    num_resamples: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap interval of a success rate.

    A flat sequence: resample episodes, statistic = the mean. Per-group lists (e.g. one list per task):
    a stratified bootstrap that resamples episodes within each group and takes the mean of the group
    means, i.e. the interval of the task-averaged success rate with the set of tasks held fixed (tasks
    are chosen, not sampled). Seeded, so an evaluation's tables are reproducible; vectorized over
    resamples."""
    if num_resamples < 1:
        raise ValueError(f"num_resamples must be >= 1, got {num_resamples}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    if len(successes) == 0:
        raise ValueError("bootstrap_ci needs at least one outcome, got none")
    grouped = isinstance(successes[0], (Sequence, np.ndarray)) and not isinstance(successes[0], str)
    groups = [np.asarray(g, dtype=np.float64) for g in (successes if grouped else [successes])]
    rng = np.random.default_rng(seed)
    means = np.zeros(num_resamples)
    for i, g in enumerate(groups):
        if g.ndim != 1 or g.size == 0:
            raise ValueError(f"group {i} must be a non-empty flat sequence of outcomes, got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise ValueError(f"group {i} has non-finite outcomes")
        means += g[rng.integers(0, g.size, size=(num_resamples, g.size))].mean(axis=1)
    means /= len(groups)
    tail = (1.0 - level) / 2
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return (float(low), float(high))


def cluster_bootstrap_draws(
    outcomes: Sequence[Sequence[Sequence[float]]],
    num_resamples: int = 2000,
    seed: int = 0,
    shared_blocks: bool = False,
) -> np.ndarray:
    """The `num_resamples` resampled task-averaged means behind `cluster_bootstrap_ci` (which see)."""
    if num_resamples < 1:
        raise ValueError(f"num_resamples must be >= 1, got {num_resamples}")
    if not outcomes:
        raise ValueError("cluster_bootstrap_ci needs at least one task, got none")
    tasks = [[np.asarray(b, dtype=np.float64) for b in blocks] for blocks in outcomes]
    for t, arrays in enumerate(tasks):
        if not arrays or any(a.ndim != 1 or a.size == 0 for a in arrays):
            raise ValueError(f"task {t}: every block must be a non-empty flat sequence of outcomes")
    if shared_blocks and len({len(a) for a in tasks}) != 1:
        raise ValueError("shared_blocks=True needs the same number of blocks in every task")
    rng = np.random.default_rng(seed)
    shared = rng.integers(0, len(tasks[0]), size=(num_resamples, len(tasks[0]))) if shared_blocks else None
    total = np.zeros(num_resamples)
    for arrays in tasks:
        drawn = (
            shared if shared is not None else rng.integers(0, len(arrays), size=(num_resamples, len(arrays)))
        )
        sums, counts = np.zeros(num_resamples), np.zeros(num_resamples)
        for j, a in enumerate(arrays):
            times = (drawn == j).sum(axis=1)  # how often block j is drawn in each resample
            for k in range(1, int(times.max()) + 1):  # each draw of a block resamples its episodes anew
                picked = times >= k
                draws = a[rng.integers(0, a.size, size=(int(picked.sum()), a.size))].sum(axis=1)
                sums[picked] += draws
                counts[picked] += a.size
        total += sums / counts
    return total / len(tasks)


def cluster_bootstrap_ci(
    outcomes: Sequence[Sequence[Sequence[float]]],
    num_resamples: int = 2000,
    seed: int = 0,
    level: float = 0.95,
    shared_blocks: bool = False,
) -> tuple[float, float]:
    """Percentile interval of a task-averaged mean from outcomes[task][block][episode]: each resample draws
    seed blocks (a training seed x noise seed each) with replacement, then episodes within each drawn block.

    Seeds are sampled, tasks chosen: the interval widens when one seed's policy is much better than another's,
    which an episode-only bootstrap would hide. `shared_blocks=True` (every task has the same blocks, in the
    same order) draws one set of blocks per resample for all tasks, so a seed effect common to every task
    stays in the task average's variance. Outcomes may be successes (0/1) or paired differences (-1/0/1).
    With a handful of blocks the block-level variance is itself poorly estimated: read the interval as a
    rough guide, not an exact coverage statement."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    return _percentiles(cluster_bootstrap_draws(outcomes, num_resamples, seed, shared_blocks), level)


def _percentiles(draws: np.ndarray, level: float) -> tuple[float, float]:
    tail = (1.0 - level) / 2
    low, high = np.quantile(draws, [tail, 1.0 - tail])
    return (float(low), float(high))


def stratified_bootstrap_ci(
    strata: Sequence[tuple[Sequence[Sequence[Sequence[float]]], bool]],
    num_resamples: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile interval of the mean over strata of each stratum's task-averaged mean; each stratum is
    (outcomes[task][block][episode], shared_blocks) as in `cluster_bootstrap_ci`. Strata are resampled
    independently (stratum i with seed + i): separately trained policies (a suite's policy each) share no
    seed effect even where their seed blocks carry the same labels, so pairing their blocks would be wrong."""
    if not strata:
        raise ValueError("stratified_bootstrap_ci needs at least one stratum, got none")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    draws = [
        cluster_bootstrap_draws(outcomes, num_resamples, seed + i, shared)
        for i, (outcomes, shared) in enumerate(strata)
    ]
    return _percentiles(np.mean(draws, axis=0), level)


def minimum_detectable_difference(
    n_pairs: int, discordant_rate: float = 0.3, alpha: float = 0.05, power: float = 0.8
) -> float:
    """Smallest success-rate difference a paired (McNemar) design of n_pairs detects with the given power.

    For sizing an evaluation before running it. Normal approximation (Connor 1987): with psi the fraction
    of discordant pairs and delta = p_a_only - p_b_only the true difference,
        sqrt(n) * delta = z_{1-alpha/2} * sqrt(psi) + z_{power} * sqrt(psi - delta^2),
    solved for delta (the larger root of a quadratic):
        delta = sqrt(psi) * (z_a * sqrt(n) + z_b * sqrt(n + z_b^2 - z_a^2)) / (n + z_b^2),
    which is ~ (z_a + z_b) * sqrt(psi / n) for large n. psi is a planning guess (0.3 suits two policies
    near 50-70% success that share most failures; a pilot run's (a_only + b_only) / n gives a better one).
    Rough: the exact test is conservative at small n, so the true detectable difference is a bit larger.
    A result above psi means no difference is detectable at that size (|delta| <= psi always)."""
    if n_pairs < 1:
        raise ValueError(f"n_pairs must be >= 1, got {n_pairs}")
    if not 0.0 < discordant_rate <= 1.0:
        raise ValueError(f"discordant_rate must lie in (0, 1], got {discordant_rate}")
    for name, value in (("alpha", alpha), ("power", power)):
        if not 0.0 < value < 1.0:
            raise ValueError(f"{name} must lie in (0, 1), got {value}")
    z_a = NormalDist().inv_cdf(1.0 - alpha / 2)
    z_b = NormalDist().inv_cdf(power)
    n = float(n_pairs)
    root = math.sqrt(max(0.0, n + z_b * z_b - z_a * z_a))
    return math.sqrt(discordant_rate) * (z_a * math.sqrt(n) + z_b * root) / (n + z_b * z_b)


def stratified_sign_flip(
    diffs_by_task: Sequence[Sequence[float]],
    max_support: int = 2_000_000,
    num_resamples: int = 200_000,
    seed: int = 0,
) -> float:
    """Two-sided p-value of the task-averaged paired difference T = mean over tasks of mean_i d[t][i].

    d[t][i] in {-1, 0, 1} is one pair's success difference in task t. Under H0 the two outcomes of a pair
    are exchangeable, so every nonzero difference flips sign independently, within its own task: a
    permutation test stratified by task, which never mixes tasks the way a pooled 2x2 table does. With
    w_t = lcm(n) / n_t, T * lcm(n) * len(tasks) = sum_t w_t * S_t with S_t = 2 B_t - k_t and
    B_t ~ Binomial(k_t, 1/2) over task t's k_t discordant pairs: the exact null distribution is the
    convolution of those scaled binomials, used when its support has at most `max_support` points;
    otherwise a seeded Monte Carlo over sign flips estimates p. With equal n per task it is exact
    McNemar on the pooled discordant pairs."""
    tasks = [np.asarray(d, dtype=np.float64) for d in diffs_by_task]
    if not tasks or any(t.ndim != 1 or t.size == 0 for t in tasks):
        raise ValueError("stratified_sign_flip needs at least one task, each a non-empty flat sequence")
    for i, t in enumerate(tasks):
        if not np.all(np.isin(t, (-1.0, 0.0, 1.0))):
            raise ValueError(f"task {i}: paired differences must be -1, 0 or 1")
    lcm = math.lcm(*(t.size for t in tasks))
    weights = [lcm // t.size for t in tasks]
    flips = [int(np.count_nonzero(t)) for t in tasks]
    observed = abs(sum(w * int(t.sum()) for w, t in zip(weights, tasks, strict=True)))
    if sum(flips) == 0:
        return 1.0
    span = sum(w * k for w, k in zip(weights, flips, strict=True))
    if 2 * span + 1 <= max_support:
        dist = np.ones(1)  # index j: value j - (current span)
        for w, k in zip(weights, flips, strict=True):
            pmf = np.exp([_log_binom_half(k, b) for b in range(k + 1)])
            step = np.zeros(2 * w * k + 1)
            step[:: 2 * w] = pmf  # value w * (2b - k) at index w * 2b
            dist = np.convolve(dist, step)
        values = np.arange(dist.size) - span
        return float(min(1.0, dist[np.abs(values) >= observed].sum()))
    rng = np.random.default_rng(seed)
    total = np.zeros(num_resamples)
    for w, k in zip(weights, flips, strict=True):
        if k:
            total += w * (2 * rng.binomial(k, 0.5, size=num_resamples) - k)
    return float((1 + np.sum(np.abs(total) >= observed)) / (1 + num_resamples))


def _log_binom_half(k: int, b: int) -> float:
    """log of C(k, b) / 2^k."""
    return math.lgamma(k + 1) - math.lgamma(b + 1) - math.lgamma(k - b + 1) - k * math.log(2.0)
