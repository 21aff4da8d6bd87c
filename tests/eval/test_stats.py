"""Paired tests and intervals of vla.eval.stats against known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vla.eval.stats import (
    bootstrap_ci,
    cluster_bootstrap_ci,
    holm_bonferroni,
    mcnemar_exact,
    minimum_detectable_difference,
    paired_comparison,
    stratified_bootstrap_ci,
    wilson_interval,
)
from vla.types import EpisodeResult


def _results(strategy: str, outcomes: list[bool], task: str = "Lift", seeds: list[int] | None = None):
    seeds = seeds if seeds is not None else list(range(100, 100 + len(outcomes)))
    return [
        EpisodeResult(task, strategy, i, s, ok, 50, 3, 3) for i, (s, ok) in enumerate(zip(seeds, outcomes))
    ]


@pytest.mark.parametrize(
    ("b", "c", "expected"),
    [
        (0, 5, 0.0625),
        (5, 0, 0.0625),
        (3, 3, 1.0),
        (1, 9, 0.021484375),
        (0, 0, 1.0),
        (0, 1, 1.0),
        (2, 8, 0.109375),
    ],
)
def test_mcnemar_exact_known_values(b, c, expected):
    assert mcnemar_exact(b, c) == pytest.approx(expected, abs=1e-15)


def test_mcnemar_exact_large_counts_and_validation():
    p = mcnemar_exact(2000, 2300)  # exact integer tail, no overflow
    assert 0.0 < p < 1e-3
    with pytest.raises(ValueError, match="b must be"):
        mcnemar_exact(-1, 3)
    with pytest.raises(ValueError, match="c must be"):
        mcnemar_exact(1, 2.0)


def test_paired_comparison_counts():
    a = _results("aac", [True, True, False, False, True, True])
    b = _results("fixed", [True, False, True, False, False, False])
    out = paired_comparison(a, list(reversed(b)))  # pairing is by seed, not by position
    assert out["n_pairs"] == 6
    assert (out["both"], out["a_only"], out["b_only"], out["neither"]) == (1, 3, 1, 1)
    assert out["difference"] == pytest.approx(4 / 6 - 2 / 6)
    assert out["p_value"] == mcnemar_exact(3, 1)


def test_paired_comparison_pairs_by_task_and_seed():
    a = _results("aac", [True], task="Lift", seeds=[7]) + _results("aac", [False], task="Door", seeds=[7])
    b = _results("fixed", [False], task="Door", seeds=[7]) + _results(
        "fixed", [False], task="Lift", seeds=[7]
    )
    out = paired_comparison(a, b)
    assert (out["a_only"], out["neither"]) == (1, 1)


def test_paired_comparison_rejects_unpaired_input_naming_the_seeds():
    a = _results("aac", [True, False, True], seeds=[1, 2, 3])
    b = _results("fixed", [True, False, True], seeds=[1, 2, 4])
    with pytest.raises(
        ValueError, match=r"only in results_a \[Lift/seed=3\].*only in results_b \[Lift/seed=4\]"
    ):
        paired_comparison(a, b)
    with pytest.raises(ValueError, match="ambiguous"):
        paired_comparison(a + a[:1], b)
    with pytest.raises(ValueError, match="at least one pair"):
        paired_comparison([], [])


def test_holm_bonferroni_known_example():
    assert holm_bonferroni([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm_bonferroni([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    assert holm_bonferroni([]) == []
    with pytest.raises(ValueError):
        holm_bonferroni([0.1, float("nan")])


def test_bootstrap_ci_contains_the_mean_and_narrows_with_more_data():
    rng = np.random.default_rng(1)
    small = (rng.random(40) < 0.6).tolist()
    large = (rng.random(1000) < 0.6).tolist()
    lo_s, hi_s = bootstrap_ci(small)
    lo_l, hi_l = bootstrap_ci(large)
    assert lo_s <= np.mean(small) <= hi_s
    assert lo_l <= np.mean(large) <= hi_l
    assert hi_l - lo_l < (hi_s - lo_s) / 2
    assert bootstrap_ci(small) == (lo_s, hi_s)  # seeded
    assert bootstrap_ci([True] * 10) == (1.0, 1.0)
    # close to Wilson's interval for a moderate n
    w_lo, w_hi = wilson_interval(sum(large), len(large))
    assert abs(lo_l - w_lo) < 0.01 and abs(hi_l - w_hi) < 0.01


def test_bootstrap_ci_groups_average_the_group_means():
    groups = [[True] * 30 + [False] * 10, [False] * 5 + [True] * 5]  # 0.75 and 0.5
    lo, hi = bootstrap_ci(groups)
    assert lo <= 0.625 <= hi
    flat_lo, flat_hi = bootstrap_ci(groups[0] + groups[1])  # pooled mean 0.7, not the task average
    assert flat_lo <= 0.7 <= flat_hi
    with pytest.raises(ValueError, match="group 1"):
        bootstrap_ci([[True], []])
    with pytest.raises(ValueError, match="level"):
        bootstrap_ci([True, False], level=1.0)


def _exact_mcnemar_power(n: int, psi: float, delta: float, alpha: float = 0.05) -> float:
    """P(exact McNemar rejects) when a pair is discordant w.p. psi, and a discordant pair favours a w.p. q."""
    q = (psi + delta) / (2 * psi)
    power = 0.0
    for d in range(n + 1):
        p_d = math.comb(n, d) * psi**d * (1 - psi) ** (n - d)
        reject = sum(
            math.comb(d, k) * q**k * (1 - q) ** (d - k)
            for k in range(d + 1)
            if mcnemar_exact(k, d - k) <= alpha
        )
        power += p_d * reject
    return power


def test_minimum_detectable_difference_matches_exact_power_roughly():
    delta = minimum_detectable_difference(60, discordant_rate=0.3)
    assert 0.0 < delta < 0.3
    assert 0.7 < _exact_mcnemar_power(60, 0.3, delta) < 0.9
    # ~ (z_a + z_b) sqrt(psi / n) for large n, shrinking as 1/sqrt(n)
    assert minimum_detectable_difference(10_000, 0.3) == pytest.approx(
        (1.959964 + 0.841621) * math.sqrt(0.3 / 1e4), rel=0.01
    )
    assert minimum_detectable_difference(400) < minimum_detectable_difference(100)
    with pytest.raises(ValueError):
        minimum_detectable_difference(0)
    with pytest.raises(ValueError):
        minimum_detectable_difference(50, discordant_rate=0.0)


def _sign_flip_by_enumeration(tasks: list[list[int]]) -> float:
    """Every assignment of signs to the nonzero differences, the task-averaged statistic in exact fractions."""
    import itertools
    from fractions import Fraction

    nonzero = [(t, i) for t, d in enumerate(tasks) for i, x in enumerate(d) if x]

    def statistic(signs) -> Fraction:
        return sum(
            Fraction(sum(s for (tt, _), s in zip(nonzero, signs, strict=True) if tt == t), len(d))
            for t, d in enumerate(tasks)
        )

    observed = abs(statistic([tasks[t][i] for t, i in nonzero]))
    flips = list(itertools.product((-1, 1), repeat=len(nonzero)))
    return sum(abs(statistic(s)) >= observed for s in flips) / len(flips)


@pytest.mark.parametrize(
    "tasks",
    [
        [[1, 0, -1, 1, 1], [1, 1, 0], [-1, 1, 1, 1]],  # unequal task sizes: weights 1/n_t
        [[1, 1, 1, 0, 0, 0, -1]],
        [[1, -1], [0, 0, 1, 1, 1, 1, -1]],
        [[0, 0], [1, 1, 1]],
    ],
)
def test_stratified_sign_flip_matches_brute_force(tasks) -> None:
    from vla.eval.stats import stratified_sign_flip

    expected = _sign_flip_by_enumeration(tasks)
    assert stratified_sign_flip(tasks) == pytest.approx(expected, rel=1e-12)
    assert stratified_sign_flip(tasks, max_support=1, num_resamples=50_000) == pytest.approx(
        expected, abs=0.01
    )


def test_stratified_sign_flip_is_pooled_mcnemar_at_equal_sizes_and_keeps_tasks_apart() -> None:
    from vla.eval.stats import mcnemar_exact, stratified_sign_flip

    lift, door = [1] * 7 + [-1] * 2 + [0] * 11, [1] * 3 + [-1] * 5 + [0] * 12
    assert stratified_sign_flip([lift, door]) == pytest.approx(mcnemar_exact(10, 7), rel=1e-12)
    # opposite effects in tasks of different sizes: weighted per task, not pooled
    small, large = [1] * 6 + [0] * 4, [-1] * 6 + [0] * 94
    assert stratified_sign_flip([small, large]) < mcnemar_exact(6, 6) == 1.0
    with pytest.raises(ValueError, match="-1, 0 or 1"):
        stratified_sign_flip([[0.5, 1]])
    assert stratified_sign_flip([[0, 0, 0]]) == 1.0


def test_a_pair_errored_in_any_strategy_leaves_every_comparison() -> None:
    from vla.eval.stats import task_evaluation
    from vla.types import EpisodeResult

    results = [
        EpisodeResult("Lift", s, i, 10 + i, ok, 5, 1, 1, "died" if (s, i) == ("c", 1) else None)
        for s, wins in (("a", [1, 1, 0]), ("b", [0, 0, 0]), ("c", [1, 0, 1]))
        for i, ok in enumerate(map(bool, wins))
    ]
    ev = task_evaluation("Lift", results, {}, "a")
    assert ev.comparisons["b"]["n_pairs"] == 2 and ev.comparisons["b"]["a_only"] == 0  # seed 11 left out
    assert all(row["episodes"] == 2 and row["dropped_pairs"] == 1 for row in ev.summary.values())


def test_strata_are_bootstrapped_apart_so_seed_labels_they_share_pair_nothing() -> None:
    # two suites' policies whose seed 0 and seed 1 are opposite: drawing one set of blocks for both (the
    # shared-blocks bootstrap) pairs them and hides each suite's seed spread; strata drawn apart keep it
    suite_a = [[[1.0] * 20, [0.0] * 20]]
    suite_b = [[[0.0] * 20, [1.0] * 20]]
    paired = cluster_bootstrap_ci(suite_a + suite_b, shared_blocks=True)
    apart = stratified_bootstrap_ci([(suite_a, True), (suite_b, True)])
    assert paired == (0.5, 0.5)
    assert apart[0] <= 0.25 and apart[1] >= 0.75
    # one stratum is the plain interval
    assert stratified_bootstrap_ci([(suite_a, True)]) == cluster_bootstrap_ci(suite_a, shared_blocks=True)
    assert stratified_bootstrap_ci([(suite_b + suite_b, False)], seed=3) == cluster_bootstrap_ci(
        suite_b + suite_b, seed=3
    )
    with pytest.raises(ValueError, match="at least one stratum"):
        stratified_bootstrap_ci([])
    with pytest.raises(ValueError, match="level"):
        stratified_bootstrap_ci([(suite_a, True)], level=1.5)


# Inference over tasks ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("means", "expected"),
    [
        # 8 patterns of +-0.1 +-0.2 +-0.05: |sum| >= 0.25 for +++, ++-, --+, --- only
        ([0.1, 0.2, -0.05], 4 / 8),
        # 16 patterns; |sum| = 0.65 - 2 x (the flipped values' sum) >= 0.55 for the empty flip and {0.05}
        ([0.3, 0.1, 0.2, -0.05], 4 / 16),
        ([1.0, 2.0, 3.0], 2 / 8),  # only all-plus and all-minus reach |6|
        ([0.0, 0.0], 1.0),  # nothing to flip: every pattern ties
    ],
)
def test_the_sign_flip_over_task_means_is_the_hand_count(means, expected) -> None:
    from vla.eval.task_stats import sign_flip_test

    p, method = sign_flip_test(means)
    assert p == pytest.approx(expected, abs=1e-12) and method.startswith("exact over all")


def test_beyond_the_exact_limit_the_sign_flip_is_a_seeded_monte_carlo_near_the_exact_p() -> None:
    from vla.eval.task_stats import sign_flip_test

    means = list(np.random.default_rng(4).normal(0.03, 0.1, size=12))
    exact, _ = sign_flip_test(means)
    approx, method = sign_flip_test(means, max_exact=5, num_resamples=40_000, seed=7)
    assert (
        approx == pytest.approx(exact, abs=0.01) and "Monte Carlo over 40000" in method and "seed 7" in method
    )
    assert sign_flip_test(means, max_exact=5, num_resamples=40_000, seed=7)[0] == approx
    with pytest.raises(ValueError, match="non-empty"):
        sign_flip_test([])
    with pytest.raises(ValueError, match="non-finite"):
        sign_flip_test([0.1, float("nan")])


def test_opposite_task_effects_are_significant_pooled_over_pairs_and_not_over_tasks() -> None:
    from vla.eval.stats import stratified_sign_flip
    from vla.eval.task_stats import sign_flip_test, task_bootstrap_ci

    # 10 tasks of 100 pairs: 6 gain 30 pp, 4 lose 25 pp; pooled that is +8 pp on 1000 pairs
    gain, loss = [1] * 30 + [0] * 70, [-1] * 25 + [0] * 75
    tasks = [gain] * 6 + [loss] * 4
    assert stratified_sign_flip(tasks) < 1e-3  # every pair its own unit
    means = [float(np.mean(t)) for t in tasks]
    p, _ = sign_flip_test(means)
    assert p > 0.2  # 10 task means, 4 of them against
    low, high = task_bootstrap_ci(means)
    assert low < 0 < high and np.mean(means) == pytest.approx(0.08)


def test_the_task_bootstrap_resamples_within_each_stratum() -> None:
    from vla.eval.task_stats import task_bootstrap_ci, task_bootstrap_draws

    values, suites = [0.0] * 5 + [1.0] * 5, ["a"] * 5 + ["b"] * 5
    # within a suite every task is the same: each draw keeps 5 of each, the mean never moves
    assert task_bootstrap_ci(values, suites) == (0.5, 0.5)
    low, high = task_bootstrap_ci(values)  # unstratified, the draws mix the suites
    assert low < 0.35 and high > 0.65
    # unequal suites: tasks weigh the same, or (weigh_strata) suites do
    values, suites = [0.0] * 2 + [1.0] * 6, ["a"] * 2 + ["b"] * 6
    assert set(task_bootstrap_draws(values, suites, num_resamples=50)) == {0.75}
    assert set(task_bootstrap_draws(values, suites, num_resamples=50, weigh_strata=True)) == {0.5}
    # a draw resamples tasks with replacement: varied values inside a stratum do move it
    draws = task_bootstrap_draws([0.0, 1.0, 0.2, 0.8], ["a", "a", "b", "b"], num_resamples=2000, seed=1)
    assert draws.min() < 0.5 < draws.max() and np.all((draws >= 0.1) & (draws <= 0.9))
    assert np.array_equal(draws, task_bootstrap_draws([0.0, 1.0, 0.2, 0.8], ["a", "a", "b", "b"], 2000, 1))
    with pytest.raises(ValueError, match="one stratum per task"):
        task_bootstrap_draws([0.1, 0.2], ["a"])
