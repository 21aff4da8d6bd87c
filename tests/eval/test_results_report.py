"""scripts/report.py's engine: the paper-layout table, paired AAC comparisons and cost, from records."""

from __future__ import annotations

from pathlib import Path

import pytest

from vla.eval.records import write_episodes_csv, write_records_csv
from vla.eval.results_report import build_report, load_evaluation
from vla.types import EpisodeResult, ReplanRecord


def write_eval(root: Path) -> None:
    wins = {
        "Lift": {"fixed": [1, 1, 0, 0], "fixed_h4": [1, 1, 1, 0], "aac": [1, 1, 1, 1]},
        "Stack": {"fixed": [0, 0, 0, 0], "fixed_h4": [1, 0, 0, 0], "aac": [1, 1, 0, 0]},
    }
    for task, by_strategy in wins.items():
        results, records = [], {}
        for name, outcomes in by_strategy.items():
            size = {"fixed": 16, "fixed_h4": 4}.get(name)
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


def test_report_from_records(tmp_path: Path) -> None:
    write_eval(tmp_path / "eval")
    results, records = load_evaluation(tmp_path / "eval")
    text = build_report(results, records, tmp_path / "docs", command="python scripts/evaluate.py ...")
    assert "| strategy | Lift | Stack | average |" in text
    assert "| aac | **100.0 [51, 100]** | **50.0 [15, 85]** | **75.0" in text
    # AAC vs the best fixed (fixed_h4: 4/8 overall): AAC alone wins 2 pairs, loses none
    assert "| AAC vs best fixed (fixed_h4) | 8 | 2 | 0 | +25.0 | 0.5 |" in text
    assert "| AAC vs h = 16 | 8 | 4 | 0 | +50.0 | 0.125 |" in text
    assert "| aac | 20.0 | 5.0 |" in text
    assert (tmp_path / "docs" / "results.md").read_text() == text
    assert (tmp_path / "docs" / "results" / "heatmap_Lift_aac.png").stat().st_size > 0
    with pytest.raises(FileNotFoundError, match=r"episodes\.csv"):
        load_evaluation(tmp_path / "nothing")
