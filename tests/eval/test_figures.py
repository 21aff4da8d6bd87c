"""Figures of vla.report.figures from hand-made records: valid PNGs, written atomically."""

from __future__ import annotations

import numpy as np
import pytest

from vla.report import figures as plots
from vla.types import ReplanRecord

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
H = 8


def aac_records(num_episodes: int = 3, seed: int = 0) -> list[ReplanRecord]:
    """AAC-like replans: chunk sizes that vary over the episode, with h_E, xi, bound and E(t)."""
    rng = np.random.default_rng(seed)
    out = []
    for episode in range(num_episodes):
        step, inference = 0, 0
        while step < 120:
            h_e, xi = int(rng.integers(2, H + 1)), int(rng.integers(2, H + 1))
            entropy = np.cumsum(rng.random(H)).round(4).tolist()
            extra = {
                "h_entropy": h_e,
                "xi": xi,
                "bound": "xi" if xi >= h_e else "entropy",
                "entropy": entropy,
            }
            size = max(h_e, xi)
            out.append(ReplanRecord(episode % 2, episode, inference, step, size, 20, 12.5 + step, extra))
            step, inference = step + size, inference + 1
    return out


def fixed_records(h: int = 4) -> list[ReplanRecord]:
    return [ReplanRecord(0, 0, i, i * h, h, 1, 3.0) for i in range(20)]


def summary(**rates: tuple[int, int]) -> dict[str, dict]:
    from vla.eval.stats import wilson_interval

    out = {}
    for name, (k, n) in rates.items():
        low, high = wilson_interval(k, n)
        out[name] = {
            "successes": k,
            "episodes": n,
            "success_rate": k / n,
            "success_low": low,
            "success_high": high,
            "mean_length": 100.0,
            "samples_per_episode": 10.0,
        }
    return out


def assert_png(path, tmp_path):
    assert path.exists() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert not [p for p in tmp_path.rglob("*") if ".tmp-" in p.name], "temp file left behind"


def test_chunk_size_heatmap(tmp_path):
    out = plots.chunk_size_heatmap(aac_records(), tmp_path / "sub" / "heatmap.png", horizon=H, title="aac")
    assert out == tmp_path / "sub" / "heatmap.png"
    assert_png(out, tmp_path)
    # a constant chunk size and an explicit bin width work too
    assert_png(
        plots.chunk_size_heatmap(fixed_records(), tmp_path / "fixed.png", horizon=H, step_bin=7), tmp_path
    )


def test_chunk_size_heatmap_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="at least one"):
        plots.chunk_size_heatmap([], tmp_path / "x.png", horizon=H)
    with pytest.raises(ValueError, match="chunk sizes"):
        plots.chunk_size_heatmap(fixed_records(h=12), tmp_path / "x.png", horizon=H)
    assert not list(tmp_path.iterdir())


def test_entropy_curves(tmp_path):
    records = aac_records() + fixed_records()  # non-AAC records are ignored
    assert_png(plots.entropy_curves(records, tmp_path / "entropy.png", title="E(t)", max_curves=5), tmp_path)
    with pytest.raises(ValueError, match="entropy"):
        plots.entropy_curves(fixed_records(), tmp_path / "none.png")


def test_success_bars(tmp_path):
    s = summary(fixed=(20, 50), fixed_h4=(31, 50), aac=(50, 50), bid=(0, 50))
    assert_png(plots.success_bars(s, tmp_path / "bars.png", title="Lift"), tmp_path)


def test_success_vs_chunk_size(tmp_path):
    s = summary(
        fixed=(20, 50), fixed_h2=(25, 50), fixed_h4=(31, 50), fixed_h8=(28, 50), aac=(40, 50), bid=(30, 50)
    )
    described = {
        "fixed": {"kind": "fixed", "h": 16},
        "fixed_h2": {"kind": "fixed", "h": 2},
        "fixed_h4": {"kind": "fixed", "h": 4},
        "fixed_h8": {"kind": "ema", "h": 8},  # an EMA blend, whatever its name
        "aac": {"kind": "aac"},
    }
    fixed = plots.fixed_chunk_sizes(described)
    assert fixed == {"fixed": 16, "fixed_h2": 2, "fixed_h4": 4}
    assert_png(plots.success_vs_chunk_size(s, tmp_path / "sweep.png", fixed), tmp_path)
    with pytest.raises(ValueError, match="fixed"):
        plots.success_vs_chunk_size(summary(aac=(1, 2)), tmp_path / "none.png", fixed)


def test_a_failed_plot_leaves_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "bars.png"
    target.write_bytes(b"old")

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr("matplotlib.figure.Figure.savefig", boom)
    with pytest.raises(RuntimeError):
        plots.success_bars(summary(aac=(1, 2)), target)
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["bars.png"]


def test_point_labels_do_not_cover_each_other():
    """The robosuite report's budgets: BID (938) and AAC (960) printed their names over each other."""
    samples = np.array([15.0, 29.0, 36.0, 93.0, 207.0, 262.0, 938.0, 960.0, 1140.0])
    rates = np.array([0.74, 0.79, 0.69, 0.58, 0.50, 0.76, 0.77, 0.71, 0.70])
    fig = plots._new_figure()
    ax = fig.add_subplot()
    ax.errorbar(samples, rates, yerr=0.04, fmt="o")
    ax.set_xscale("log")
    ax.set_ylim(0.0, 1.05)
    names = ["fixed_h16", "ema", "fixed_h8", "fixed_h4", "fixed_h2", "ensemble", "bid", "aac", "aac_pilot"]
    labels = plots.place_point_labels(ax, samples, rates, rates - 0.04, rates + 0.04, names)
    renderer = fig.canvas.get_renderer()
    boxes = [label.get_window_extent(renderer) for label in labels]
    assert sorted(label.get_text() for label in labels) == sorted(names)
    for i, box in enumerate(boxes):
        assert not any(box.overlaps(other) for other in boxes[i + 1 :]), labels[i].get_text()


def test_suite_success_marks_the_published_rate_of_each_bar(tmp_path):
    """Rows with a published rate, without one (None), and published-only rows (the paper's post hoc
    best fixed h, which has no bar of ours) draw into one valid PNG, written atomically."""
    rows = [
        {"group": "s1", "strategy": "fixed_h16", "success": 0.7, "low": 0.6, "high": 0.8, "published": 0.9},
        {"group": "s1", "strategy": "aac", "success": 0.8, "low": 0.7, "high": 0.9, "published": 0.95},
        {"group": "s1", "strategy": "published fixed_h4", "published": 0.93},
        {"group": "s2", "strategy": "aac", "success": 0.5, "low": 0.4, "high": 0.6, "published": None},
    ]
    path = plots.suite_success(rows, tmp_path / "suites.png")
    assert path.read_bytes()[:8] == PNG_MAGIC and not list(tmp_path.glob("*.tmp*"))
