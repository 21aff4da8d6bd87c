"""One evaluation's report is a benchmark of one block: the same tables from its records and its
evaluation.json, through the same code as the benchmark's."""

from __future__ import annotations

from pathlib import Path

import pytest

from vla.eval.records import write_description, write_episodes_csv, write_records_csv
from vla.report.benchmark import write_report
from vla.report.sources import load_evaluation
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
