"""The rules of ../shared/docs/benchmark-protocol.md as code.

- Seed sets: pilot, main and confirmatory initial states come from different roots, and a check proves
  that the episode seeds a grid uses in one set never occur in another.
- Registration: before the main run, the design (tasks, conditions, strategies and their parameters, n
  per cell, caps, seed set, primary tests, pilot-chosen values) is written to docs/preregistration.md;
  the run compares its own design with it and lists every deviation.
- Caps: a task's rollout cap must be at least twice the pilots' median successful length and above
  every pilot success.
- Choices made on pilot records only: the best fixed h per task and the checkpoint per task.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path

from vla.types import EpisodeResult
from vla.utils.io import atomic_path
from vla.utils.seeding import derive_seed

SEED_ROOTS = {"pilot": 101, "main": 202, "confirm": 303}
REGISTERED = ("experiment", "parts", "conditions", "horizons", "strategies", "primary", "choices")
BASE_SUCCESS_BAND = (0.5, 0.9)  # where a paired difference carries information


# Seed sets ------------------------------------------------------------------------------------------------
def block_seed(seed_set: str, train_seed: int, noise_seed: int) -> int:
    """The initial-state seed of a (training seed, noise seed) block in one seed set."""
    if seed_set not in SEED_ROOTS:
        raise ValueError(f"seed_set must be one of {sorted(SEED_ROOTS)}, got {seed_set!r}")
    return derive_seed("block", SEED_ROOTS[seed_set], train_seed, noise_seed)


def check_disjoint(
    tasks: Sequence[str], episodes: int, train_seeds: Sequence[int], noise_seeds: Sequence[int]
) -> dict[str, int]:
    """The episode seeds (vla.eval.rollout.episode_seeds) of every seed set for this grid; raises if two
    sets share one. Returns how many distinct seeds each set uses."""
    from vla.eval.rollout import episode_seeds

    used: dict[str, set[tuple[str, int]]] = {}
    for name in SEED_ROOTS:
        used[name] = {
            (task, s)
            for task in tasks
            for t in train_seeds
            for n in noise_seeds
            for s in episode_seeds(task, episodes, block_seed(name, t, n))
        }
    names = list(used)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            shared = used[a] & used[b]
            if shared:
                raise ValueError(f"seed sets {a} and {b} share initial states {sorted(shared)[:5]}")
    return {name: len(seeds) for name, seeds in used.items()}


# Registration ---------------------------------------------------------------------------------------------
def design(grid: Mapping) -> dict:
    """What a registration fixes, from a grid.json-shaped mapping (the rest is bookkeeping)."""
    return json.loads(json.dumps({k: grid.get(k) for k in REGISTERED}, sort_keys=True))


def write_registration(grid: Mapping, path: str | Path) -> Path:
    """docs/preregistration.md: the design in words, then as JSON (what `read_registration` compares)."""
    d = design(grid)
    lines = [
        "# Pre-registration",
        "",
        "Written before the main run by `python scripts/benchmark.py grid=<name> register=true`; the report "
        "compares the run with the JSON below and lists every deviation. Everything not named a primary "
        "test is secondary (Holm within the secondary family) and exploratory.",
        "",
        "## Primary tests",
        "",
        *[
            f"- **{p['name']}**: {p['comparison']} ({p.get('test', 'stratified sign-flip')})"
            for p in d["primary"] or []
        ],
        "",
        f"## Design (policy `experiment={d['experiment']}`)",
        "",
    ]
    for name, part in (d["parts"] or {}).items():
        lines.append(
            f"- part `{name}`: {', '.join(part['strategies'])} on {', '.join(part['tasks'])} under "
            f"{', '.join(part['conditions'])}; training seeds {part['train_seeds']} x noise seeds "
            f"{part['noise_seeds']} x {part['episodes']} initial states, seed set {part.get('seed_set')}"
        )
    lines += ["", "```json", json.dumps(d, indent=1, sort_keys=True), "```", ""]
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path


def read_registration(path: str | Path) -> dict:
    text = Path(path).read_text()
    start, end = text.find("```json\n"), text.rfind("\n```")
    if start < 0 or end <= start:
        raise ValueError(f"{path}: no ```json block with the registered design")
    return json.loads(text[start + len("```json\n") : end])


def deviations(registered: Mapping, delivered: Mapping) -> list[str]:
    """Every leaf where the delivered design differs from the registered one, as `key.path: a -> b`."""
    out: list[str] = []

    def walk(a, b, where: str) -> None:
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            for key in sorted(set(a) | set(b)):
                walk(a.get(key), b.get(key), f"{where}.{key}" if where else str(key))
        elif a != b:
            out.append(f"{where}: registered {json.dumps(a)}, ran {json.dumps(b)}")

    walk(design(registered), design(delivered), "")
    return out


# Caps -----------------------------------------------------------------------------------------------------
def check_caps(
    pilot: Sequence[EpisodeResult], caps: Mapping[str, int], factor: float = 2.0
) -> dict[str, dict]:
    """Per task: the pilots' successful lengths against its cap. Raises, naming every task whose cap is
    below `factor` x the median successful length or not above the longest pilot success."""
    report, problems = {}, []
    for task in sorted({r.task for r in pilot}):
        lengths = [r.length for r in pilot if r.task == task and r.success and not r.error]
        if task not in caps:
            problems.append(f"{task}: no rollout cap (horizons.{task})")
            continue
        if not lengths:
            problems.append(f"{task}: no pilot success to set its cap from")
            continue
        median, longest, cap = statistics.median(lengths), max(lengths), caps[task]
        report[task] = {"cap": cap, "median_success_length": median, "longest_success": longest}
        if cap < factor * median or cap <= longest:
            problems.append(
                f"{task}: cap {cap} is below {factor:g} x the pilots' median successful length {median:g} "
                f"or not above their longest success {longest} (needs >= {max(factor * median, longest + 1):g})"
            )
    if problems:
        raise ValueError("rollout caps do not fit the pilot episodes:\n  " + "\n  ".join(problems))
    return report


# Choices on pilot records only ----------------------------------------------------------------------------
def success_rates(results: Sequence[EpisodeResult]) -> dict[tuple[str, str], float]:
    """(task, strategy) -> success rate, errored episodes left out."""
    cells: dict[tuple[str, str], list[bool]] = {}
    for r in results:
        if not r.error:
            cells.setdefault((r.task, r.strategy), []).append(bool(r.success))
    return {k: sum(v) / len(v) for k, v in cells.items()}


def best_fixed_h(pilot: Sequence[EpisodeResult], fixed: Mapping[str, int]) -> dict[str, str]:
    """Per task, the fixed-chunk strategy with the highest pilot success (ties: the longer h, fewer
    replans). `fixed`: {strategy: h}. Only pilot episodes go in: the choice cannot see the main run."""
    rates = success_rates(pilot)
    out = {}
    for task in sorted({t for t, _ in rates}):
        ranked = [(rates[(task, s)], h, s) for s, h in fixed.items() if (task, s) in rates]
        if ranked:
            out[task] = max(ranked)[2]
    return out


def select_checkpoints(
    pilot_by_checkpoint: Mapping[str, Sequence[EpisodeResult]],
    strategy: str,
    band: tuple[float, float] = BASE_SUCCESS_BAND,
) -> dict[str, dict]:
    """Per task, the checkpoint whose pilot success under `strategy` is highest within `band` (the base
    policy the paired test needs), or None with the reason when no checkpoint reaches the band."""
    rates = {ckpt: success_rates(results) for ckpt, results in pilot_by_checkpoint.items()}
    tasks = sorted({t for r in rates.values() for (t, s) in r if s == strategy})
    out = {}
    for task in tasks:
        found = {ckpt: r[(task, strategy)] for ckpt, r in rates.items() if (task, strategy) in r}
        inside = {c: v for c, v in found.items() if band[0] <= v <= band[1]}
        if inside:
            best = max(sorted(inside), key=inside.get)
            out[task] = {"checkpoint": best, "pilot_success": inside[best]}
        else:
            out[task] = {
                "checkpoint": None,
                "reason": f"no checkpoint within {band[0]:.0%}-{band[1]:.0%} at {strategy} "
                f"(pilot: {', '.join(f'{c} {v:.0%}' for c, v in sorted(found.items()))}); dropped",
            }
    return out


def pilot_results(episodes: Sequence, parts: Mapping[str, Mapping]) -> list[EpisodeResult]:
    """The results of the blocks whose grid part ran on the pilot seed set (`report.sources.Episode`s
    and grid.json's `parts`): what every choice above may look at."""
    return [e.result for e in episodes if (parts.get(e.block.part) or {}).get("seed_set") == "pilot"]


def check_pilot_caps(root: str | Path, parts: Mapping[str, Mapping], caps: Mapping[str, int]) -> dict:
    """`check_caps` on the pilot parts' records under a benchmark root; refuses when there are none."""
    from vla.report.sources import load_benchmark

    pilot_parts = [n for n, p in parts.items() if (p or {}).get("seed_set") == "pilot"]
    if not pilot_parts:
        raise ValueError(
            "no grid part runs on the pilot seed set (seed_set: pilot): caps need pilot episodes"
        )
    try:
        episodes, _ = load_benchmark(root, pilot_parts)
    except FileNotFoundError:
        raise ValueError(
            f"no pilot records under {root} for parts {pilot_parts}: run the pilot first"
        ) from None
    return check_caps(pilot_results(episodes, parts), caps)


def choose_on_pilot(episodes: Sequence, parts: Mapping[str, Mapping], fixed: Mapping[str, int]) -> dict:
    """The best fixed h per task from a whole benchmark's episodes, main runs included: only the pilot
    part's episodes are read, so the choice cannot depend on the states it is then compared on."""
    return best_fixed_h(pilot_results(episodes, parts), fixed)
