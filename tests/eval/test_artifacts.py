"""Evaluation artifacts: CSV round trips, the markdown table, and the whole directory, written atomically."""

from __future__ import annotations

import pytest

from vla.eval import records as csvs
from vla.eval.stats import paired_comparison, summarize, task_evaluation
from vla.report import artifacts, tables
from vla.types import EpisodeResult, ReplanRecord

DESCRIBE = {
    "fixed": {"kind": "fixed", "h": 16},
    "fixed_h4": {"kind": "fixed", "h": 4},
    "aac": {"kind": "aac"},
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
H = 8
SEEDS = [11, 12, 13, 14, 15, 16, 17, 18]
OUTCOMES = {
    "fixed": [True, False, False, False, True, False, False, False],
    "fixed_h4": [True, True, False, False, True, False, True, False],
    "aac": [True, True, True, False, True, True, True, True],
}


def results(task: str = "Lift") -> list[EpisodeResult]:
    out = []
    for name, outcomes in OUTCOMES.items():
        for i, (seed, ok) in enumerate(zip(SEEDS, outcomes)):
            error = "worker died: EOFError" if (name, i) == ("fixed", 3) else None
            out.append(
                EpisodeResult(task, name, i, seed, ok, 40 + i, 5, 5 * (20 if name == "aac" else 1), error)
            )
    return out


def records() -> dict[str, list[ReplanRecord]]:
    aac = []
    for i, (h_e, xi) in enumerate([(2, 3), (5, 2), (8, 4), (3, 3)]):
        extra = {
            "h_entropy": h_e,
            "xi": xi,
            "bound": "xi" if xi >= h_e else "entropy",
            "entropy": [0.1 * t + 0.0001 * i for t in range(H)],
        }
        aac.append(ReplanRecord(0, 0, i, 8 * i, max(h_e, xi), 20, 10.0 / 3 + i, extra))
    fixed_h4 = [ReplanRecord(1, 2, i, 4 * i, 4, 1, 1.25, {}) for i in range(5)]
    bid = [ReplanRecord(0, 1, 0, 0, 8, 15, 7.5, {"forward_contrast": False})]
    return {"aac": aac, "fixed_h4": fixed_h4, "bid": bid}


def no_temp_files(root) -> bool:
    return not [p for p in root.rglob("*") if ".tmp-" in p.name]


def test_episodes_csv_round_trip(tmp_path):
    original = results()
    path = csvs.write_episodes_csv(original, tmp_path / "episodes.csv")
    assert csvs.read_episodes_csv(path) == original
    assert no_temp_files(tmp_path)


def test_read_episodes_csv_rejects_other_columns(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("task,strategy\nLift,aac\n")
    with pytest.raises(ValueError, match="expected columns"):
        csvs.read_episodes_csv(path)


def test_records_csv_columns_and_round_trip(tmp_path):
    original = records()
    path = csvs.write_records_csv(original, "Lift", tmp_path / "records.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",")[:13] == [
        "task",
        "strategy",
        "env",
        "episode",
        "inference",
        "step",
        "chunk_size",
        "num_samples",
        "ms",
        "h_entropy",
        "xi",
        "bound",
        "entropy",
    ]
    assert len(lines) == 1 + sum(len(v) for v in original.values())
    first = lines[1].split(",")
    assert first[:2] == ["Lift", "aac"] and first[9:12] == ["2", "3", "xi"]
    assert first[12].count(";") == H - 1
    assert csvs.read_records_csv(path) == original
    assert no_temp_files(tmp_path)


def test_success_table_markdown_bold_best_and_p_values():
    res = results()
    summary = summarize(res)
    by = {n: [r for r in res if r.strategy == n] for n in OUTCOMES}
    comparisons = {n: paired_comparison(by[n], by["fixed"]) for n in ("fixed_h4", "aac")}
    table = tables.success_table_markdown(summary, "fixed", comparisons, title="Lift")
    lines = table.splitlines()
    header = next(line for line in lines if line.startswith("| strategy"))
    assert "McNemar p" in header and "Holm p" in header and "Δ vs fixed" in header
    aac_row = next(line for line in lines if line.startswith("| **aac**"))
    # fixed's episode 3 errored (its worker died): that pair has no outcome and leaves every row
    assert "**100.0%**" in aac_row and "7/7" in aac_row
    # aac vs fixed: 5 wins, 0 losses, p = 2 / 2**5; fixed_h4 vs fixed: 2/0, p = 0.5; Holm: 2 * 0.0625
    assert "+71.4 pp" in aac_row and "| 5/0 | 0.0625 | 0.125 |" in aac_row
    h4_row = next(line for line in lines if line.startswith("| fixed_h4 |"))
    assert "+28.6 pp" in h4_row and "| 2/0 | 0.500 | 0.500 |" in h4_row and "| 4/7 |" in h4_row
    assert "(reference)" in next(line for line in lines if line.startswith("| fixed |"))
    note = "**1 episode pair(s) left out of every row**"
    assert note in table and "(errored episodes per strategy: fixed: 1)" in table
    assert table.replace(note, "").count("**") == 4  # only the best row is bold
    # without a reference: the plain columns only
    plain = tables.success_table_markdown(summary)
    assert "McNemar" not in plain and "**aac**" in plain
    with pytest.raises(ValueError, match="reference"):
        tables.success_table_markdown(summary, "ema")


def test_write_evaluation_artifacts(tmp_path):
    out = tmp_path / "eval" / "Lift"
    paths = artifacts.write_evaluation_artifacts(
        out, task_evaluation("Lift", results(), records(), "fixed"), H, DESCRIBE
    )
    assert set(paths) == {
        "episodes",
        "records",
        "success_table",
        "success_bars",
        "success_vs_chunk_size",
        "heatmap_aac",  # fixed_h4 and bid have a constant chunk size: no heatmap
        "entropy_aac",
    }
    for key, path in paths.items():
        assert path.parent == out and path.stat().st_size > 0, key
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == PNG_MAGIC, key
    assert csvs.read_episodes_csv(paths["episodes"]) == results()
    assert "McNemar p" in paths["success_table"].read_text()
    assert no_temp_files(tmp_path)


def test_write_evaluation_artifacts_rejects_bad_input_before_writing(tmp_path):
    unpaired = [r for r in results() if not (r.strategy == "aac" and r.seed == 11)]
    with pytest.raises(ValueError, match="not paired"):
        task_evaluation("Lift", unpaired, records(), "fixed")
    with pytest.raises(ValueError, match="other tasks"):
        artifacts.write_evaluation_artifacts(
            tmp_path / "b", task_evaluation("Lift", results("Door"), records(), "fixed"), H, DESCRIBE
        )
    with pytest.raises(ValueError, match="reference"):
        task_evaluation("Lift", results(), records(), "ema")
    assert not list(tmp_path.iterdir())
