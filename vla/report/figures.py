"""Figures of an evaluation: chunk-size decisions over time, AAC's entropy curves, success rates.

Figures are drawn on a bare `Figure` with an Agg canvas (never pyplot): no display is needed, no global
backend is switched under other code, and no figure outlives its function. Every file is written to a
temporary sibling and renamed (`atomic_path`), so a reader never sees a half-written PNG.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from vla.utils.io import atomic_path

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.text import Text

    from vla.types import ReplanRecord


def _new_figure(width: float = 7.0, height: float = 4.0) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike) -> Path:
    final = Path(path)
    with atomic_path(final) as tmp:
        fig.savefig(tmp, format="png", dpi=120)  # explicit: the temp name does not end in .png
    return final


def chunk_size_heatmap(
    records: Sequence[ReplanRecord],
    path: str | os.PathLike,
    horizon: int,
    title: str = "",
    step_bin: int | None = None,
) -> Path:
    """The paper's "Distribution of chunk size decisions": how the chosen chunk size moves over an episode.

    x: env step at the replan, in bins of `step_bin` steps (default: ~40 bins over the longest episode);
    y: chunk size 1..horizon; colour: fraction of the replans in that step bin that chose that size (each
    column sums to 1; bins without replans are blank). The line is the mean chunk size per bin."""
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    if not records:
        raise ValueError("chunk_size_heatmap needs at least one replan record, got none")
    steps = np.array([r.step for r in records], dtype=np.int64)
    sizes = np.array([r.chunk_size for r in records], dtype=np.int64)
    if steps.min() < 0:
        raise ValueError(f"records: env steps must be >= 0, got {int(steps.min())}")
    if sizes.min() < 1 or sizes.max() > horizon:
        raise ValueError(
            f"records: chunk sizes must lie in [1, horizon={horizon}], got [{sizes.min()}, {sizes.max()}]"
        )
    if step_bin is None:
        step_bin = max(1, math.ceil((int(steps.max()) + 1) / 40))
    if step_bin < 1:
        raise ValueError(f"step_bin must be >= 1, got {step_bin}")
    bins = steps // step_bin
    num_bins = int(bins.max()) + 1
    counts = np.zeros((horizon, num_bins))
    np.add.at(counts, (sizes - 1, bins), 1.0)
    totals = counts.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(totals > 0, counts / totals, np.nan)
        mean_size = (np.arange(1, horizon + 1) @ counts) / totals
    edges_x = np.arange(num_bins + 1) * step_bin
    edges_y = np.arange(horizon + 1) + 0.5

    fig = _new_figure()
    ax = fig.add_subplot()
    mesh = ax.pcolormesh(
        edges_x, edges_y, np.ma.masked_invalid(fraction), cmap="viridis", vmin=0.0, vmax=1.0, shading="flat"
    )
    centres = (np.arange(num_bins) + 0.5) * step_bin
    has = totals > 0
    ax.plot(centres[has], mean_size[has], color="white", lw=2.2)
    ax.plot(centres[has], mean_size[has], color="tab:red", lw=1.2, label="mean chunk size")
    fig.colorbar(mesh, ax=ax, label="fraction of replans")
    ax.set_xlabel(f"env step (bins of {step_bin})")
    ax.set_ylabel("chunk size")
    ax.set_ylim(0.5, horizon + 0.5)
    ax.set_yticks(_int_ticks(horizon))
    ax.set_title(title or "Distribution of chunk size decisions")
    ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path)


def _int_ticks(horizon: int) -> list[int]:
    step = max(1, math.ceil(horizon / 8))
    ticks = list(range(1, horizon + 1, step))
    return ticks if ticks[-1] == horizon else [*ticks, horizon]


def entropy_curves(
    records: Sequence[ReplanRecord],
    path: str | os.PathLike,
    title: str = "",
    max_curves: int = 60,
    seed: int = 0,
) -> Path:
    """AAC's per-step action entropy E(t) over the chunk, t = 1..H: where the samples stop agreeing.

    Thin lines: a seeded random sample of at most `max_curves` replans (all of them would be a smear);
    thick line: the mean over every AAC replan given. Vertical markers: the mean entropy elbow h_E and,
    when recorded, the mean motion bound xi, so one sees which of the two sets h* = max(xi, h_E)."""
    aac = [r for r in records if r.extra.get("entropy")]
    if not aac:
        raise ValueError("entropy_curves needs records with extra['entropy'] (AAC replans), got none")
    length = max(len(r.extra["entropy"]) for r in aac)
    curves = np.full((len(aac), length), np.nan)
    for i, r in enumerate(aac):
        curves[i, : len(r.extra["entropy"])] = r.extra["entropy"]
    t = np.arange(1, length + 1)
    rng = np.random.default_rng(seed)
    shown = np.sort(rng.choice(len(aac), size=min(max_curves, len(aac)), replace=False))

    fig = _new_figure()
    ax = fig.add_subplot()
    for i in shown:
        ax.plot(t, curves[i], color="tab:blue", lw=0.6, alpha=0.25)
    ax.plot(t, np.nanmean(curves, axis=0), color="black", lw=2.0, label=f"mean of {len(aac)} replans")
    markers = (("h_entropy", "tab:red", "--", "mean $h_E$"), ("xi", "tab:green", ":", r"mean $\xi$"))
    for key, colour, style, label in markers:
        values = [r.extra[key] for r in aac if r.extra.get(key) is not None]
        if values:
            mean = float(np.mean(values))
            ax.axvline(mean, color=colour, ls=style, lw=1.5, label=f"{label} = {mean:.1f}")
    ax.set_xlabel("t (action index in the chunk)")
    ax.set_ylabel("E(t)")
    ax.set_xlim(1, max(length, 2))
    ax.set_title(title or "AAC action entropy over the chunk")
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def success_bars(summary: dict[str, dict], path: str | os.PathLike, title: str = "") -> Path:
    """Success rate per strategy with its Wilson 95% interval: at 50 episodes the intervals are wide, and
    a bar chart without them invites reading noise as a ranking."""
    if not summary:
        raise ValueError("success_bars needs at least one strategy, got an empty summary")
    names = list(summary)
    rates = np.array([summary[n]["success_rate"] for n in names], dtype=float)
    low = np.array([summary[n]["success_low"] for n in names], dtype=float)
    high = np.array([summary[n]["success_high"] for n in names], dtype=float)

    fig = _new_figure(max(5.0, 0.8 * len(names) + 2.0), 4.0)
    ax = fig.add_subplot()
    x = np.arange(len(names))
    ax.bar(x, rates, color="tab:blue", alpha=0.8)
    ax.errorbar(x, rates, yerr=[rates - low, high - rates], fmt="none", ecolor="black", capsize=4, lw=1.2)
    for pos, n in zip(x, names):
        row = summary[n]
        if "successes" in row and "episodes" in row:
            ax.annotate(
                f"{row['successes']}/{row['episodes']}",
                (pos, 0.0),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                fontsize="small",
                color="white" if rates[pos] > 0.1 else "black",
            )
    ax.set_xticks(x, names, rotation=30 if len(names) > 4 else 0, ha="right" if len(names) > 4 else "center")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("success rate (Wilson 95% CI)")
    ax.set_title(title or "Success rate per strategy")
    return _save(fig, path)


def fixed_chunk_sizes(strategies: Mapping[str, Mapping]) -> dict[str, int]:
    """{name: h} of the fixed-chunk strategies among `RolloutStrategy.describe()` descriptions."""
    return {name: int(d["h"]) for name, d in strategies.items() if d.get("kind") == "fixed"}


def success_vs_chunk_size(
    summary: dict[str, dict], path: str | os.PathLike, fixed_h: Mapping[str, int], title: str = ""
) -> Path:
    """Success of the fixed-chunk sweep against h (the paper's motivation: no single h is best), with the
    other strategies as horizontal reference lines. `fixed_h`: the fixed strategies' h (x)."""
    fixed = sorted((h, name) for name, h in fixed_h.items() if name in summary)
    if not fixed:
        raise ValueError(f"success_vs_chunk_size needs fixed-chunk strategies, got {list(summary)}")
    hs = np.array([h for h, _ in fixed], dtype=float)
    rates = np.array([summary[n]["success_rate"] for _, n in fixed], dtype=float)
    low = np.array([summary[n]["success_low"] for _, n in fixed], dtype=float)
    high = np.array([summary[n]["success_high"] for _, n in fixed], dtype=float)

    fig = _new_figure()
    ax = fig.add_subplot()
    ax.errorbar(
        hs, rates, yerr=[rates - low, high - rates], fmt="o-", color="black", capsize=4, label="fixed chunk"
    )
    colours = iter(["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink"])
    fixed_names = {n for _, n in fixed}
    for name, row in summary.items():
        if name not in fixed_names:
            colour = next(colours, "tab:gray")
            ax.axhline(row["success_rate"], color=colour, ls="--", lw=1.3, label=name)
    ax.set_xlabel("executed chunk size h")
    ax.set_ylabel("success rate (Wilson 95% CI)")
    ax.set_xticks(sorted(set(hs.astype(int).tolist())))
    ax.set_ylim(0.0, 1.05)
    ax.set_title(title or "Success rate vs fixed chunk size")
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def entropy_profile(profiles: Sequence[Mapping], path: str | os.PathLike, title: str = "") -> Path:
    """Mean E(t) along the chunk, one line per gripper phase of the executed chunk (`analysis.entropy_profiles`
    rows of one cell): does the entropy rise along the chunk, and near contact?"""
    if not profiles:
        raise ValueError("entropy_profile needs at least one profile row, got none")
    styles = {
        "all": ("black", "-", 2.2),
        "approach": ("tab:blue", "--", 1.4),
        "contact": ("tab:red", "-", 1.6),
        "transport": ("tab:green", ":", 1.6),
    }
    fig = _new_figure()
    ax = fig.add_subplot()
    for p in profiles:
        colour, style, width = styles.get(p["phase"], ("tab:gray", "-", 1.0))
        t = np.arange(len(p["mean_entropy"]))
        ax.plot(
            t,
            p["mean_entropy"],
            color=colour,
            ls=style,
            lw=width,
            label=f"{p['phase']} ({p['replans']} replans)",
        )
    ax.set_xlabel("t (action index in the chunk, 0 = executed first)")
    ax.set_ylabel("mean E(t)")
    ax.set_title(title or "AAC action entropy along the chunk")
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


# where a strategy's name may go beside its point (offset in points, alignment), in order of preference
LABEL_SIDES = ((5, 4, "left"), (5, -12, "left"), (-5, 4, "right"), (-5, -12, "right"), (5, 14, "left"))


def place_point_labels(
    ax: Axes,
    xs: Sequence[float],
    ys: Sequence[float],
    lows: Sequence[float],
    highs: Sequence[float],
    names: Sequence[str],
) -> list[Text]:
    """Each name beside its point, on the first side (LABEL_SIDES) where it covers no name placed before
    it and no other point's interval: strategies with nearly equal budgets (BID and AAC both draw about
    500 samples per episode) otherwise print their names over each other. Placed in x order, with the
    axes' final scale (the caller sets scale and limits first)."""
    fig = ax.get_figure()
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_display = ax.transData.transform
    bars = []
    for x, low, high in zip(xs, lows, highs, strict=True):
        (left, bottom), (right, top) = to_display((x, low)), to_display((x, high))
        bars.append(Bbox([[left - 6, bottom - 4], [right + 6, top + 4]]))
    placed: list[Text] = []
    taken: list[Bbox] = []

    def label_at(index: int, side: tuple[int, int, str]) -> tuple[Text, Bbox]:
        dx, dy, align = side
        label = ax.annotate(
            names[index], (xs[index], ys[index]), xytext=(dx, dy), textcoords="offset points", ha=align
        )
        return label, label.get_window_extent(renderer)

    for index in sorted(range(len(xs)), key=lambda i: (xs[i], ys[i])):
        others = [bar for i, bar in enumerate(bars) if i != index]
        for side in LABEL_SIDES:
            label, box = label_at(index, side)
            if not any(box.overlaps(other) for other in taken + others):
                break
            label.remove()
        else:  # crowded on every side: the first, as before
            label, box = label_at(index, LABEL_SIDES[0])
        placed.append(label)
        taken.append(box)
    return placed


def success_vs_samples(points: Sequence[Mapping], path: str | os.PathLike, title: str = "") -> Path:
    """Success against samples drawn per episode (log x), one point per strategy with its 95% interval:
    what each strategy bought with its inference budget (AAC draws N per replan, fixed h one)."""
    if not points:
        raise ValueError("success_vs_samples needs at least one strategy, got none")
    samples = np.array([p["samples"] for p in points], dtype=float)
    if samples.min() <= 0:
        raise ValueError(f"samples per episode must be > 0 for a log axis, got {samples.min()}")
    rates = np.array([p["success"] for p in points], dtype=float)
    low = np.array([p["low"] for p in points], dtype=float)
    high = np.array([p["high"] for p in points], dtype=float)
    fig = _new_figure()
    ax = fig.add_subplot()
    ax.errorbar(samples, rates, yerr=[rates - low, high - rates], fmt="o", color="black", capsize=4)
    ax.set_xscale("log")
    ax.set_xlabel("samples drawn per episode (log)")
    ax.set_ylabel("success rate (95% CI)")
    ax.set_ylim(0.0, 1.05)
    ax.set_title(title or "Success vs inference budget")
    place_point_labels(ax, samples, rates, low, high, [p["strategy"] for p in points])
    return _save(fig, path)


def suite_success(rows: Sequence[Mapping], path: str | os.PathLike, title: str = "") -> Path:
    """Our success per suite and strategy (bars, seed-block 95% intervals) with the published rate of the
    same strategy marked on its bar: the suite table beside the paper's row, where a reader wants to see
    at a glance how far apart the two are and whether the ordering of the arms is the same.

    `rows` are vla.report.suites rows of one condition: `group`, `strategy`, and `success` / `low` /
    `high` where we ran it, `published` where the paper gives it (rows with only the latter are skipped:
    the paper's post hoc best fixed h, which has no bar of ours)."""
    ours = [r for r in rows if "success" in r]
    if not ours:
        raise ValueError("suite_success needs at least one row with our success, got none")
    groups = list(dict.fromkeys(r["group"] for r in ours))
    arms = list(dict.fromkeys(r["strategy"] for r in ours))
    width = 0.8 / len(arms)
    fig = _new_figure(max(6.0, 1.0 + 0.45 * len(groups) * len(arms)), 4.2)
    ax = fig.add_subplot()
    marked = False
    for k, arm in enumerate(arms):
        colour = f"C{k % 10}"
        for g, group in enumerate(groups):
            row = next((r for r in ours if (r["group"], r["strategy"]) == (group, arm)), None)
            if row is None:
                continue
            x = g - 0.4 + width * (k + 0.5)
            ax.bar(x, row["success"], width * 0.9, color=colour, label=arm if g == 0 else None)
            ax.errorbar(
                x,
                row["success"],
                yerr=[[row["success"] - row["low"]], [row["high"] - row["success"]]],
                fmt="none",
                ecolor="black",
                capsize=2,
                lw=1.0,
            )
            if row.get("published") is not None:
                ax.plot(
                    [x - width * 0.45, x + width * 0.45],
                    [row["published"]] * 2,
                    color="black",
                    lw=2.5,
                    label=None if marked else "published (same strategy)",
                )
                marked = True
    ax.set_xticks(range(len(groups)), groups)
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("success rate (95% CI)")
    ax.set_title(title or "Success per suite")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")  # outside: bars reach 1
    return _save(fig, path)
