"""The rules of ../shared/docs/benchmark-protocol.md as code.

- Seed sets: pilot, main and confirmatory initial states come from different roots, and a check proves
  that the episode seeds a grid uses in one set never occur in another.
- Registration (vla.registration): the design written before the main run, and its deviations.
- Caps: a task's rollout cap must be at least twice the pilots' median successful length and above
  every pilot success, and no pilot success may lie in the last 10% of the cap the pilot ran under (that
  cap may have cut longer successes off: raise it and rerun the pilot block before registering). Lengths
  are held against caps in the steps the cap counts (`cap_steps`: LIBERO's 10 wait steps included).
- Choices made on pilot records only: the best fixed h per task and the checkpoint per task.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

from vla.envs.initial_states import episode_seeds
from vla.eval.benchmark_records import load_benchmark
from vla.eval.caps import CENSORED_SHARE, cap_steps, check_caps, near_cap, suggest_caps
from vla.types import EpisodeResult
from vla.utils.seeding import derive_seed

SEED_ROOTS = {"pilot": 101, "main": 202, "confirm": 303}
BASE_SUCCESS_BAND = (0.5, 0.9)  # where a paired difference carries information


# Seed sets ------------------------------------------------------------------------------------------------
INITIAL_STATES = ("sampled", "official")  # a grid part's starts: LIBERO's sampler (the default) or its files
HELD_OUT_SEED_SETS = ("main", "confirm")  # the seed sets registered tests run on; the pilot's never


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


# Caps -----------------------------------------------------------------------------------------------------
def censored_pilots(
    root: str | Path, parts: Mapping[str, Mapping], caps: Mapping[str, int], share: float = CENSORED_SHARE
) -> list[dict]:
    """Per pilot block and task, the longest success (in the steps the cap counts, `cap_steps`) when it
    lies in the last `share` of the cap that part ran under (`caps` with the part's `horizons` over them):
    that cap may have cut longer successes off,
    so caps fitted to the pilot's successes would be fitted to a censored maximum. Only the tasks the
    held-out parts evaluate (every task when none is held out)."""
    held_out = [p for p in parts.values() if (p or {}).get("seed_set") in HELD_OUT_SEED_SETS]
    evaluated = {t for p in held_out for t in p.get("tasks", [])}
    longest: dict[tuple, int] = {}
    for name, part in parts.items():
        if (part or {}).get("seed_set") != "pilot":
            continue
        for e in _records_of(root, name):
            r = e.result
            if r.success and not r.error and (not evaluated or r.task in evaluated):
                key = (name, e.block.condition, e.block.train_seed, e.block.noise_seed, r.task)
                longest[key] = max(longest.get(key, 0), cap_steps(r))
    out = []
    for (name, condition, t, n, task), length in sorted(longest.items()):
        cap = {**caps, **(parts[name].get("horizons") or {})}.get(task)
        if cap and near_cap(length, cap, share):
            block = f"{name}/{condition}/seed{t}/noise{n}/{task}"
            out.append({"part": name, "block": block, "task": task, "longest_success": length, "cap": cap})
    return out


def check_uncensored(
    root: str | Path, parts: Mapping[str, Mapping], caps: Mapping[str, int], share: float = CENSORED_SHARE
) -> None:
    """Refuse a registration whose pilot has a success in the last `share` of its own cap
    (`censored_pilots`): raise that pilot part's cap and rerun the block first."""
    found = censored_pilots(root, parts, caps, share)
    if found:
        raise ValueError(
            f"pilot successes in the last {share:.0%} of their cap (the cap may have cut longer ones off, "
            "so caps fitted to them fit a censored maximum):\n  "
            + "\n  ".join(
                f"{c['task']}: longest pilot success {c['longest_success']} steps of a cap of {c['cap']} in "
                f"{c['block']}: raise parts.{c['part']}.caps.{c['task']} and rerun that pilot block"
                for c in found
            )
            + "\nbefore registering"
        )


def pilot_caps(root: str | Path, parts: Mapping[str, Mapping]) -> dict[str, int]:
    """`suggest_caps` over every pilot part's records."""
    names = [n for n, p in parts.items() if (p or {}).get("seed_set") == "pilot"]
    return suggest_caps([e.result for n in names for e in _records_of(root, n)])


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
    """The results of the blocks whose grid part ran on the pilot seed set (`vla.eval.benchmark_records.Episode`s
    and grid.json's `parts`): what every choice above may look at."""
    return [e.result for e in episodes if (parts.get(e.block.part) or {}).get("seed_set") == "pilot"]


def check_pilot_caps(
    root: str | Path, parts: Mapping[str, Mapping], caps: Mapping[str, int], strict: bool = True
) -> dict:
    """`check_caps` on every pilot part's records under a benchmark root (the checkpoint sweep's too: a
    cap must not truncate any pilot success), for each held-out part's tasks under that part's own caps
    (`caps` with the part's `horizons` over them, as the jobs run); every pilot task under `caps` when no
    part is held out. Refuses when there are no pilot records; `strict=False` (fixed caps) only reports."""
    pilot_parts = [n for n, p in parts.items() if (p or {}).get("seed_set") == "pilot"]
    if not pilot_parts:
        raise ValueError(
            "no grid part runs on the pilot seed set (seed_set: pilot): caps need pilot episodes"
        )
    results = [e.result for name in pilot_parts for e in _records_of(root, name)]  # parts share states
    held_out = {n: p for n, p in parts.items() if (p or {}).get("seed_set") in HELD_OUT_SEED_SETS}
    evaluated = {t for p in held_out.values() for t in p.get("tasks", [])}
    if evaluated:  # the caps that matter are those the main run uses; a dropped task has none
        results = [r for r in results if r.task in evaluated]
    if not results:
        raise ValueError(f"no pilot records under {root} for parts {pilot_parts}: run the pilot first")
    if not held_out:
        return check_caps(results, caps, strict=strict)
    report: dict[str, dict] = {}
    for name, part in held_out.items():
        rows = [r for r in results if not part.get("tasks") or r.task in part["tasks"]]
        try:
            report.update(check_caps(rows, {**caps, **(part.get("horizons") or {})}, strict=strict))
        except ValueError as err:
            raise ValueError(f"parts.{name}: {err}") from None
    return report


def choose_on_pilot(episodes: Sequence, parts: Mapping[str, Mapping], fixed: Mapping[str, int]) -> dict:
    """The best fixed h per task from a whole benchmark's episodes, main runs included: only the pilot
    part's episodes are read, so the choice cannot depend on the states it is then compared on."""
    return best_fixed_h(pilot_results(episodes, parts), fixed)


# The pilot as a whole: every choice the main run needs, from the pilot parts' records ---------------------
def sweep_parts(parts: Mapping[str, Mapping]) -> dict[str, str]:
    """The pilot's checkpoint sweep: {part: its checkpoint} of the pilot parts that name one."""
    return {
        n: p["checkpoint"] for n, p in parts.items() if p.get("seed_set") == "pilot" and p.get("checkpoint")
    }


def choose_variant(
    results: Sequence[EpisodeResult], variants: Mapping[str, Mapping], keys: Sequence[str], prefer: str
) -> dict:
    """The variant (of one strategy kind) with the highest task-averaged pilot success, ties to `prefer`
    (the paper's settings) and then by name; {chosen, params: its `keys`, rates}."""
    rates = success_rates(results)
    tasks = sorted({t for t, _ in rates})
    means = {
        s: sum(rates[(t, s)] for t in tasks) / len(tasks)
        for s in variants
        if tasks and all((t, s) in rates for t in tasks)
    }
    if not means:
        return {}
    chosen = max(sorted(means), key=lambda s: (means[s], s == prefer))
    return {
        "chosen": chosen,
        "params": {k: variants[chosen][k] for k in keys if k in variants[chosen]},
        "rates": means,
    }


# The tuned arms: {arm: (the strategy kind its candidates share, the parameters it takes from the best
# candidate, the candidate that wins ties: the published setting)}. An arm whose kind the pilot part never
# ran is not chosen.
TUNED_ARMS: dict[str, tuple[str, tuple[str, ...], str]] = {
    "aac_pilot": ("aac", ("alpha", "execute"), "aac"),
    "relative_pilot": ("relative", ("tau", "execute"), "relative"),
}


def pilot_choices(
    root: str | Path,
    grid: Mapping,
    base: str = "fixed_h16",
    tuned: Mapping[str, tuple[str, Sequence[str], str]] = TUNED_ARMS,
) -> dict:
    """What the main run takes from the pilot, computed from the pilot parts' records only (a grid.json
    record: `parts`, `strategies`):
    - `checkpoints`: per task, from the checkpoint sweep (`select_checkpoints` at `base`); `dropped`: the
      tasks no checkpoint brings into the band, with the reason;
    - `best_fixed_h`: per kept task, from the pilot part (the chosen checkpoints, every strategy);
    - `strategy_params`: per tuned arm (`TUNED_ARMS`), its keys from the best of the main variants of its
      kind the pilot parts ran.
    `evidence` holds the rates each choice rests on, for the report."""
    parts, strategies = grid["parts"], grid.get("strategies") or {}
    groups = grid.get("policy_tasks") or {}  # a policy serving several tasks is chosen for on their pool
    band = tuple(grid.get("checkpoint_band") or BASE_SUCCESS_BAND)
    by_checkpoint: dict[str, list[EpisodeResult]] = {}
    for name, checkpoint in sweep_parts(parts).items():
        by_checkpoint.setdefault(checkpoint, []).extend(e.result for e in _records_of(root, name))
    pooled = {c: pool_by_policy(v, groups) for c, v in by_checkpoint.items()}
    selected = expand_to_tasks(select_checkpoints(pooled, base, band) if pooled else {}, groups)
    out: dict = {
        "checkpoints": {t: s["checkpoint"] for t, s in selected.items() if s["checkpoint"]},
        "dropped": {t: s["reason"] for t, s in selected.items() if not s["checkpoint"]},
    }
    pilot = [n for n, p in parts.items() if p.get("seed_set") == "pilot" and not p.get("checkpoint")]
    results = [
        e.result for name in pilot for e in _records_of(root, name) if e.result.task not in out["dropped"]
    ]
    fixed = {s: d["h"] for s, d in strategies.items() if d.get("kind") == "fixed" and d.get("role") == "main"}
    pooled_results = pool_by_policy(results, groups)
    out["best_fixed_h"] = expand_to_tasks(best_fixed_h(pooled_results, fixed), groups)
    chosen_variants = {}
    for arm, (kind, keys, prefer) in tuned.items():
        variants = {
            s: d
            for s, d in strategies.items()
            if d.get("kind") == kind and d.get("role") == "main" and s not in tuned
        }
        variant = choose_variant(results, variants, keys, prefer=prefer)
        if variant:
            chosen_variants[arm] = variant
    out["strategy_params"] = {arm: v["params"] for arm, v in chosen_variants.items()}
    out["evidence"] = {
        "checkpoint_rates": {
            c: {t: r for (t, s), r in success_rates(v).items() if s == base} for c, v in by_checkpoint.items()
        },
        "pilot_rates": {f"{t}/{s}": r for (t, s), r in success_rates(results).items()},
        "variants": chosen_variants,
        "band": list(band),
    }
    if groups:  # what the choices rest on: each policy's pool
        out["evidence"]["pooled_checkpoint_rates"] = {
            c: {t: r for (t, s), r in success_rates(v).items() if s == base} for c, v in pooled.items()
        }
        out["evidence"]["pooled_pilot_rates"] = {
            f"{t}/{s}": r for (t, s), r in success_rates(pooled_results).items()
        }
    return out


def pool_by_policy(
    results: Sequence[EpisodeResult], groups: Mapping[str, Sequence[str]]
) -> list[EpisodeResult]:
    """The results with each task renamed to the policy that serves it (`policy_tasks`), so that a policy
    serving a suite is chosen for on the suite's pooled episodes."""
    policy_of = {t: p for p, tasks in groups.items() for t in tasks}
    return [dataclasses.replace(r, task=policy_of.get(r.task, r.task)) for r in results]


def expand_to_tasks(per_policy: Mapping, groups: Mapping[str, Sequence[str]]) -> dict:
    """A choice per policy as a choice per task: every task a policy serves takes the policy's."""
    return {t: value for key, value in per_policy.items() for t in groups.get(key, [key])}


def _records_of(root: str | Path, part: str) -> list:
    """One part's episodes (`vla.eval.benchmark_records.Episode`), none when it has not run yet."""
    try:
        return load_benchmark(root, [part])[0]
    except FileNotFoundError:
        return []


CHOSEN = ("checkpoints", "dropped", "best_fixed_h", "strategy_params")


def check_choices(root: str | Path, grid: Mapping) -> dict:
    """Refuse a registration whose `choices` are not what the pilot records give (`pilot_choices`), whose
    pilot part did not evaluate the chosen checkpoints, or whose main parts keep a dropped task. Returns
    the computed choices."""
    computed = pilot_choices(root, grid)
    given = grid.get("choices") or {}
    problems = [
        f"choices.{k}: the grid has {json.dumps(given.get(k) or {}, sort_keys=True)}, the pilot records give "
        f"{json.dumps(computed[k], sort_keys=True)}"
        for k in CHOSEN
        if (given.get(k) or {}) != computed[k]
    ]
    parts = grid["parts"]
    for name, part in parts.items():
        if part.get("seed_set") in ("main", "confirm"):
            kept = sorted(set(part["tasks"]) & set(computed["dropped"]))
            if kept:
                problems.append(f"parts.{name} evaluates {kept}, which the pilot dropped")
        if part.get("seed_set") != "pilot" or part.get("checkpoint"):
            continue
        for job in sorted(Path(root, name).glob("*/seed*/noise*/metrics_*.job.json")):
            policy = job.name[len("metrics_") : -len(".job.json")]
            ckpt = next((a for a in json.loads(job.read_text())["argv"] if a.startswith("ckpt_path=")), "")
            wants = {
                computed["checkpoints"].get(t) for t in (grid.get("policy_tasks") or {}).get(policy, [policy])
            }
            for want in sorted(w for w in wants if w):
                if not ckpt.endswith(f"/{want}"):
                    problems.append(
                        f"{job}: the pilot evaluated {ckpt}, not the chosen {want}: rerun the pilot part"
                    )
    if problems:
        raise ValueError(
            "the grid's choices do not follow from the pilot records:\n  "
            + "\n  ".join(problems)
            + "\n`python scripts/benchmark.py grid=<name> choose=true` prints the choices to put in the grid"
        )
    return computed
