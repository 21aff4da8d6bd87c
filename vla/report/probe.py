"""The entropy probe's report (vla.eval.entropy_probe): a table of what each candidate cause does to the
slope of E(t) along the chunk, and the mean curves. Data in, markdown and figures out."""

from __future__ import annotations

import json
from pathlib import Path

from vla.utils.io import atomic_path

NOTE = (
    "E(t): AAC's per-step entropy of N sampled chunks (normalized actions, as AAC computes it) at chunk step "
    "t, averaged over demonstration states; slope: least squares per step; change: E(H-1) - E(0). "
    "pos / rot / grip: its terms. raw: the same entropy in the env's action units. scale-free pos: "
    "the raw translation entropy minus 3 log |mean sampled translation|, i.e. with the motion's "
    "magnitude taken out. r: correlation over t of the translation entropy with log |mean translation|. "
    "motion: |mean sampled translation| and |demonstrated translation|, first step -> last."
)


def probe_table(result: dict) -> list[str]:
    lines = [
        "| checkpoint | flow steps | phase | states | E slope | E change | pos slope | rot slope | grip change "
        "| raw E slope | scale-free pos slope | r(pos, log motion) | sampled motion | demo motion |",
        "|---" * 14 + "|",
    ]
    for r in result["rows"]:
        motion, demo = r["mean_motion"]["mean"], r["demo_motion"]["mean"]
        lines.append(
            f"| {r['checkpoint']} | {r['flow_steps']} | {r['phase']} | {r['states']} "
            f"| {r['entropy']['slope']:+.3f} | {r['entropy']['change']:+.2f} "
            f"| {r['entropy_pos']['slope']:+.3f} | {r['entropy_rot']['slope']:+.3f} "
            f"| {r['entropy_grip']['change']:+.3f} | {r['entropy_raw']['slope']:+.3f} "
            f"| {r['scale_free_pos']['slope']:+.3f} | {r['r_entropy_pos_log_motion']:+.2f} "
            f"| {motion[0]:.3f} -> {motion[-1]:.3f} | {demo[0]:.3f} -> {demo[-1]:.3f} |"
        )
    return [*lines, ""]


def probe_figure(result: dict, path: Path) -> Path:
    """E(t) per checkpoint and flow steps (all states), and the scale-free translation entropy beside it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    labels = list(dict.fromkeys(r["checkpoint"] for r in result["rows"]))
    steps = sorted({r["flow_steps"] for r in result["rows"]})
    styles = dict(zip(steps, [":", "-", "--", "-."] * 4, strict=False))  # flow steps: the line style
    colors = {c: f"C{i % 10}" for i, c in enumerate(labels)}  # checkpoint: the colour
    for r in result["rows"]:
        if r["phase"] != "all":
            continue
        style = {"color": colors[r["checkpoint"]], "linestyle": styles[r["flow_steps"]]}
        label = f"{r['checkpoint']}, K={r['flow_steps']}"
        axes[0].plot(r["entropy"]["mean"], label=label, **style)
        axes[1].plot(r["scale_free_pos"]["mean"], label=label, **style)
    axes[0].set(title="E(t), as AAC computes it", xlabel="chunk step t", ylabel="entropy (nats)")
    axes[1].set(title="translation entropy, magnitude removed", xlabel="chunk step t")
    axes[1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def _shown(path: str) -> str:
    """A path relative to the working directory when it lies under it (reports move between machines)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return path


def write_probe_report(result: dict, out_dir: str | Path, title: str = "Entropy probe") -> Path:
    """results.md, probe.json and figures/entropy_probe.png in `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = {
        **result,
        "dataset": _shown(result["dataset"]),
        "checkpoints": {k: _shown(v) for k, v in result["checkpoints"].items()},
    }
    with atomic_path(out / "probe.json") as tmp:
        tmp.write_text(json.dumps(result, indent=1) + "\n")
    figure = probe_figure(result, out / "figures" / "entropy_probe.png")
    phases = ", ".join(f"{p} {n}" for p, n in result["phases"].items())
    lines = [
        f"# {title}",
        "",
        f"{result['states']} demonstration states of `{result['dataset']}` ({phases}), "
        f"N = {result['num_samples']} samples each; checkpoints: "
        + ", ".join(f"{k} = `{v}`" for k, v in result["checkpoints"].items()),
        "",
        NOTE,
        "",
        *probe_table(result),
        f"![E(t)](figures/{figure.name})",
        "",
    ]
    with atomic_path(out / "results.md") as tmp:
        tmp.write_text("\n".join(lines))
    return out / "results.md"
