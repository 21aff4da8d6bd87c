"""LIBERO suites beside the paper's Table 1 (vla.report.paper): every arm per suite and averaged, the paper's
ordering per suite, successes per 1000 model samples; and AAC's entropy profile per suite."""

from __future__ import annotations

import numpy as np
import pytest

from tests.eval.test_suite_report import suite_run
from vla.report.analysis import Analysis
from vla.report.sources import Block
from vla.types import EpisodeResult, ReplanRecord

LIBERO = {"libero_spatial": ["libero_spatial-0", "libero_spatial-1"], "libero_object": ["libero_object-0"]}


def test_every_arm_sits_beside_the_papers_row_per_suite_and_on_average() -> None:
    from vla.report.paper import PAPER_TABLE_1, paper_rows, paper_table

    a = Analysis(suite_run(states=10, suites=LIBERO))
    rows = {r["strategy"]: r for r in paper_rows(a, "nominal", LIBERO)}
    assert list(rows) == ["fixed_h16", "fixed_h4", "ensemble", "aac_pilot"]
    aac = rows["aac_pilot"]
    spatial = np.mean([a.rate("nominal", t, "aac_pilot") for t in LIBERO["libero_spatial"]])
    assert aac["paper_arm"] == "aac" and aac["ours"]["libero_spatial"] == pytest.approx(spatial)
    assert aac["ours"]["libero_10"] is None and aac["paper"]["libero_10"] == PAPER_TABLE_1["libero_10"]["aac"]
    # averages over the suites run here, each suite weighing the same, the paper's over the same suites
    obj = a.rate("nominal", "libero_object-0", "aac_pilot")
    assert aac["ours_average"] == pytest.approx((spatial + obj) / 2)
    assert aac["paper_average"] == pytest.approx((94.4 + 98.6) / 2)
    assert rows["ensemble"]["paper_arm"] is None and rows["ensemble"]["paper_average"] is None
    lines = paper_table(list(rows.values()), LIBERO)
    assert lines[0].startswith("| strategy (paper's row) | Spatial: ours | Spatial: paper | Long: ours |")
    assert next(x for x in lines if x.startswith("| aac_pilot (aac) |")).endswith(
        f"| {(94.4 + 98.6) / 2:.1f} |"
    )
    assert any("the paper's own average over its four suites: fixed_h16 94.1" in x for x in lines)


def test_the_papers_ordering_is_read_per_suite_and_said_reproduced_or_not() -> None:
    from vla.report.paper import orderings, paper_ordering

    assert paper_ordering("libero_spatial") == (True, "AAC 94.4 >= best fixed 94.0 >= h16 93.6 (fixed_h4)")
    assert paper_ordering("libero_10")[0] is False  # AAC 92.8 < h8 93.4 in the paper itself
    a = Analysis(suite_run(states=30, suites=LIBERO))  # AAC 0.8 > fixed_h4 0.6 > fixed_h16 0.5, roughly
    lines = orderings(a, "nominal", LIBERO)
    spatial = next(x for x in lines if x.startswith("- Spatial"))
    assert "with fixed_h4" in spatial and spatial.endswith("**reproduced**.")
    assert next(x for x in lines if x.startswith("- Long")).startswith("- Long (libero_10): not run here")
    flipped = suite_run(states=30, suites=LIBERO)
    for e in flipped.episodes:  # AAC now never succeeds
        if e.result.strategy == "aac_pilot":
            e.result = EpisodeResult(**{**e.result.__dict__, "success": False})
    spatial = next(x for x in orderings(Analysis(flipped), "nominal", LIBERO) if x.startswith("- Spatial"))
    assert "ours AAC 0.0 < best fixed" in spatial and spatial.endswith("**not reproduced**.")


def test_successes_per_1000_samples_divide_a_suites_successes_by_the_samples_it_drew() -> None:
    from vla.report.paper import per_sample_rows, per_sample_table

    a = Analysis(suite_run(states=10, suites=LIBERO))
    rows = {r["strategy"]: r for r in per_sample_rows(a, "nominal", LIBERO)}
    eps = [e.result for t in LIBERO["libero_object"] for e in a.by[("nominal", t, "aac_pilot")]]
    expected = 1000 * sum(r.success for r in eps) / sum(r.num_samples for r in eps)
    assert rows["aac_pilot"]["per_1000"]["libero_object"] == pytest.approx(expected)
    assert (
        rows["aac_pilot"]["samples_per_episode"] == pytest.approx(200)
        and rows["fixed_h16"]["per_1000"]["libero_10"] is None
    )
    spatial = rows["fixed_h16"]["per_1000"]["libero_spatial"]
    assert rows["fixed_h16"]["per_1000_average"] == pytest.approx(
        (spatial + rows["fixed_h16"]["per_1000"]["libero_object"]) / 2
    )
    assert per_sample_table(list(rows.values()))[0].startswith(
        "| strategy | success % (suites run) | samples per episode |"
    )


def test_only_libero_suites_get_the_papers_table() -> None:
    from vla.report.paper import paper_section

    assert paper_section(Analysis(suite_run(states=5)), {"suite_a": ["a-0"], "suite_b": ["b-0"]}) == []
    text = "\n".join(paper_section(Analysis(suite_run(states=5, suites=LIBERO)), LIBERO))
    assert "## Per suite, beside the paper's Table 1" in text and "successes per 1000 model samples" in text


def test_the_entropy_profile_per_suite_pools_its_tasks_replans_with_the_three_measures() -> None:
    from vla.report.check_tables import entropy_profile_table
    from vla.report.checks import suite_entropy_profiles

    run = suite_run(states=5, suites=LIBERO)
    block = Block("main", "nominal", 0, 0)
    rising, falling = [0.0, 0.5, 1.0], [1.0, 0.4, 0.0]
    run.records = {
        (block, "libero_spatial-0", "aac_pilot"): [
            ReplanRecord(0, i, 0, 0, 3, 20, 5.0, {"entropy": rising}) for i in range(3)
        ],
        (block, "libero_spatial-1", "aac_pilot"): [
            ReplanRecord(0, i, 0, 0, 3, 20, 5.0, {"entropy": falling}) for i in range(1)
        ],
        (block, "libero_object-0", "aac_pilot"): [
            ReplanRecord(0, i, 0, 0, 3, 20, 5.0, {"entropy": falling}) for i in range(2)
        ],
    }
    profiles = {p["task"]: p for p in suite_entropy_profiles(Analysis(run), LIBERO)}
    spatial, obj = profiles["libero_spatial"], profiles["libero_object"]
    assert spatial["replans"] == 4 and spatial["phase"] == "all"
    assert spatial["mean_entropy"] == pytest.approx([0.25, 0.475, 0.75], abs=1e-3)
    assert spatial["change"] == pytest.approx((3 * 1.0 - 1.0) / 4) and spatial["rises"] == pytest.approx(0.75)
    assert spatial["trend"] == "rising" and obj["trend"] == "falling"
    assert entropy_profile_table(list(profiles.values()), "suite")[0].startswith(
        "| condition | suite | phase |"
    )
