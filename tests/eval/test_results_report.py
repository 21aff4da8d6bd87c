"""One evaluation's report is a benchmark of one block: the same tables from its records and its
evaluation.json, through the same code as the benchmark's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vla.eval.records import write_description, write_episodes_csv, write_records_csv
from vla.report.analysis import Analysis
from vla.report.benchmark import write_report
from vla.report.sources import Block, Episode, Run, load_evaluation
from vla.types import EpisodeResult, ReplanRecord

DESCRIBE = {
    "fixed": {"kind": "fixed", "h": 16, "num_samples": 1},
    "fixed_h4": {"kind": "fixed", "h": 4, "num_samples": 1},
    "aac": {"kind": "aac", "num_samples": 20, "alpha": 3.0, "execute": "first"},
}


def write_eval(root: Path) -> None:
    wins = {
        "Lift": {"fixed": [1, 1, 0, 0], "fixed_h4": [1, 1, 1, 0], "aac": [1, 1, 1, 1]},
        "Stack": {"fixed": [0, 0, 0, 0], "fixed_h4": [1, 0, 0, 0], "aac": [1, 1, 0, 0]},
    }
    for task, by_strategy in wins.items():
        results, records = [], {}
        for name, outcomes in by_strategy.items():
            size = DESCRIBE[name].get("h")
            records[name] = []
            for ep, ok in enumerate(outcomes):
                results.append(
                    EpisodeResult(task, name, ep, 100 + ep, bool(ok), 50, 3, 3 * (20 if size is None else 1))
                )
                records[name] += [
                    ReplanRecord(0, ep, i, 10 * i, size or (4 + i), 20 if size is None else 1, 5.0)
                    for i in range(3)
                ]
        write_episodes_csv(results, root / task / "episodes.csv")
        write_records_csv(records, task, root / task / "records.csv")
    write_description(root, 16, DESCRIBE, "fixed")


def test_an_evaluation_reports_as_one_block(tmp_path: Path) -> None:
    write_eval(tmp_path / "eval")
    text = write_report(tmp_path / "eval", tmp_path / "docs", command="python scripts/evaluate.py ...")
    assert "Reproduce with `python scripts/evaluate.py ...`" in text
    assert "| strategy | Lift (n = 4) | Stack (n = 4) | average of all tasks |" in text
    assert "| aac | **100.0 [51, 100]** | **50.0 [15, 85]** | **75.0" in text
    # AAC vs the best fixed (fixed_h4: 4/8 overall): AAC alone wins 2 pairs, loses none
    assert "| nominal | aac vs fixed_h4 | 8 | 2 | 0 | +25.0" in text
    assert "| nominal | aac vs fixed | 8 | 4 | 0 | +50.0" in text
    assert "AAC minus the best fixed h (fixed_h4) = +25.0 pp" in text
    assert "| aac | 20.0 | 5.0 / 5.0 |" in text
    assert (tmp_path / "docs" / "results.md").read_text() == text
    assert (tmp_path / "docs" / "figures" / "success_vs_h_nominal_Lift.png").stat().st_size > 0
    assert not (tmp_path / "docs" / "records").exists()  # nothing to copy: the evaluation is the source


def test_missing_inputs_are_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"episodes\.csv"):
        load_evaluation(tmp_path / "nothing")
    write_eval(tmp_path / "eval")
    (tmp_path / "eval" / "evaluation.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"evaluation\.json does not exist.*rerun the evaluation"):
        load_evaluation(tmp_path / "eval")


# The checks a report makes on its own premises, built on in-memory runs --------------------------------------
MAIN = {"role": "main"}


def run_of(outcomes: dict[tuple[str, str], list[bool]], records=None, grid=None, lengths=None) -> Run:
    """A run of one block per part: outcomes[(part, strategy)] per initial state (seeds 0..n-1, so parts
    with fewer states share the first ones), Lift under nominal."""
    episodes = []
    for (part, strategy), wins in outcomes.items():
        block = Block(part, "nominal", 0, 0)
        for i, ok in enumerate(wins):
            length = (lengths or {}).get((part, strategy), [50] * len(wins))[i]
            episodes.append(Episode(block, EpisodeResult("Lift", strategy, i, i, ok, length, 1, 20)))
    strategies = {s: {**MAIN, **DESCRIBE.get(s, DESCRIBE["aac"])} for _, s in outcomes}
    for s in strategies:
        if s.startswith("aac_"):
            strategies[s] = {**strategies[s], "role": "ablation", "num_samples": 5}
    return Run(episodes, records or {}, strategies, 16, grid=grid)


def curves_run(curves: list[list[float]]) -> Run:
    block = Block("main", "nominal", 0, 0)
    recs = [ReplanRecord(0, i, 0, 0, 6, 20, 5.0, {"entropy": c}) for i, c in enumerate(curves)]
    return run_of({("main", "aac"): [True] * len(curves)}, records={(block, "Lift", "aac"): recs})


def test_a_positive_slope_alone_is_not_a_rising_profile() -> None:
    """A chunk whose entropy climbs through the middle but ends below its start: the least-squares slope is
    positive, the mean E(H-1) - E(0) negative and no replan rises, so the profile is not `rising`."""
    from vla.report.check_tables import entropy_profile_table, entropy_verdict
    from vla.report.checks import entropy_profiles, profile_trend

    hump = [t / 14 for t in range(15)] + [-0.2]  # 0 -> 1 over t = 0..14, then -0.2 at t = 15
    (profile,) = entropy_profiles(Analysis(curves_run([hump, [e + 0.1 for e in hump]])))
    assert profile["slope"] > 0 and profile["change"] == pytest.approx(-0.2) and profile["rises"] == 0
    assert profile["trend"] == "mixed"
    verdict = entropy_verdict([profile])
    assert "in 0 of 1 cells; the three disagree in Lift (nominal): slope +0.0" in verdict
    assert "mean E(H-1) - E(0) -0.20, 0% rising" in verdict
    assert entropy_profile_table([profile])[2].endswith("| -0.20 | 0% | mixed |")
    rising = [[0.1 * t for t in range(16)], [0.1 * t for t in range(16)], [0.0] * 15 + [-0.1]]
    (up,) = entropy_profiles(Analysis(curves_run(rising)))
    assert up["trend"] == "rising" and up["rises"] == pytest.approx(2 / 3)
    assert "in 1 of 1 cells (Lift (nominal): slope +0.06" in entropy_verdict([up])
    # each measure alone decides nothing: all three must agree; none of them, falling
    assert profile_trend(0.01, 0.1, 0.5) == "mixed"  # half the replans rising is not a majority
    assert profile_trend(-0.01, -0.1, 0.2) == "falling"


def test_per_cell_primary_p_values_carry_holm_over_the_distinct_cell_tests() -> None:
    """P1 (aac - fixed_h16) and P2 (aac - the pilot's best fixed h) per cell: where P2's best fixed h is
    h = 16 the cell is one test, not two; each cell's Holm p is over the distinct tests, in the table."""
    from vla.eval.stats import holm_bonferroni
    from vla.report.context import primary_table
    from vla.report.hypotheses import primary_results

    rng = np.random.default_rng(7)
    tasks = ("Lift", "Stack")
    episodes = []
    for task in tasks:
        for s, p in (("fixed_h16", 0.4), ("fixed_h4", 0.5), ("aac", 0.8)):
            for i, ok in enumerate(rng.random(40) < p):
                episodes.append(
                    Episode(Block("main", "nominal", 0, 0), EpisodeResult(task, s, i, i, ok, 50, 1, 1))
                )
    grid = {
        "parts": {"main": {"seed_set": "main", "tasks": list(tasks)}},
        "primary": [
            {"name": "P1", "comparison": "aac - fixed_h16"},
            {"name": "P2", "comparison": "aac - best_fixed_pilot"},
        ],
        "choices": {"best_fixed_h": {"Lift": "fixed_h4", "Stack": "fixed_h16"}},
    }
    strategies = {s: {**MAIN, **DESCRIBE[k]} for s, k in (("fixed_h16", "fixed"), ("fixed_h4", "fixed_h4"))}
    run = Run(episodes, {}, {**strategies, "aac": {**MAIN, **DESCRIBE["aac"]}}, 16, grid=grid, parts=["main"])
    p1, p2 = primary_results(Analysis(run))
    raw = {(c["task"], c["second"]): c["p"] for r in (p1, p2) for c in r.cells}
    assert len(raw) == 3  # Lift vs h16, Stack vs h16 (P1 and P2), Lift vs h4
    adjusted = dict(zip(raw, holm_bonferroni(list(raw.values())), strict=True))
    for c in p1.cells + p2.cells:
        assert c["p_holm"] == pytest.approx(adjusted[(c["task"], c["second"])])
        assert c["p_holm"] >= c["p"]
    lift_h4 = next(c for c in p2.cells if c["second"] == "fixed_h4")
    assert lift_h4["p_holm"] > lift_h4["p"]  # corrected for the other two tests
    text = "\n".join(primary_table([p1, p2]))
    assert "| Holm p (per-cell tests) |" in text
    assert f"| {lift_h4['p']:.3g} (exact McNemar) | {lift_h4['p_holm']:.3g} |" in text


def test_the_ablation_table_pairs_each_variant_with_aac_on_the_states_both_have() -> None:
    """The main AAC ran 8 states, the variant its first 4: AAC's row covers those 4 only, and says so."""
    from vla.report.tables import ablation_table

    run = run_of(
        {
            ("main", "fixed"): [True] * 8,
            ("main", "aac"): [True] * 4 + [False] * 4,  # 100% on the shared states, 50% on all of its own
            ("main", "aac_n5"): [True, True, False, False],  # the first 4 of the same block's states
        }
    )
    a = Analysis(run)
    lines = ablation_table(a, a.ablation_series("num_samples"))
    text = "\n".join(lines)
    assert "every row on the 4 initial states that all rows have (left out: 4 of aac's 8)" in text
    aac = next(line for line in lines if line.startswith("| aac |"))
    assert aac.startswith("| aac | 100.0 [51, 100] |")  # not 50.0: its other 4 states are left out
    assert next(line for line in lines if line.startswith("| aac_n5 |")).startswith("| aac_n5 | 50.0 ")


def test_the_report_counts_successes_in_the_last_tenth_of_the_cap() -> None:
    """Per strategy, the successes whose length lies in the last 10% of the cap their part ran under (the
    grid's horizons, the part's over them); failures, which run to the cap, never count."""
    from vla.report.check_tables import near_cap_table
    from vla.report.checks import near_cap_counts

    grid = {"horizons": {"Lift": 200}, "parts": {"main": {"horizons": {"Lift": 100}}}}
    run = run_of(
        {("main", "fixed"): [True, True, True, False], ("main", "aac"): [True, True, False, False]},
        grid=grid,
        lengths={("main", "fixed"): [95, 91, 90, 100], ("main", "aac"): [40, 99, 100, 100]},
    )
    counts = {c["strategy"]: c for c in near_cap_counts(Analysis(run))}
    assert (counts["fixed"]["near_cap"], counts["fixed"]["successes"]) == (2, 3)  # 90 is not past 90% of 100
    assert (counts["aac"]["near_cap"], counts["aac"]["successes"]) == (1, 2) and counts["aac"]["caps"] == [
        100
    ]
    table = near_cap_table(list(counts.values()))
    assert table[0] == "| strategy | Lift / nominal (cap 100) | total |"
    assert "| fixed | 2 of 3 | 2 of 3 |" in table
    assert near_cap_counts(Analysis(run_of({("main", "fixed"): [True]}))) == []  # no grid: no caps known


def test_the_near_cap_table_counts_a_libero_episodes_wait_steps_like_its_cap() -> None:
    """libero_spatial's cap of 220 counts the 10 wait steps that a recorded length leaves out: recorded
    lengths 189-210 lie in its last 22 steps (10%), so 195 and 189 count, 188 does not."""
    import dataclasses

    from vla.report.checks import near_cap_counts

    task = "libero_spatial-3"
    run = run_of(
        {("main", "fixed"): [True, True, True, False]}, lengths={("main", "fixed"): [195, 189, 188, 210]}
    )
    run.episodes = [
        dataclasses.replace(e, result=dataclasses.replace(e.result, task=task)) for e in run.episodes
    ]
    run.grid = {"horizons": {task: 220}, "parts": {"main": {}}}
    (count,) = near_cap_counts(Analysis(run))
    assert (count["near_cap"], count["successes"], count["longest"]) == (2, 3, 205)
