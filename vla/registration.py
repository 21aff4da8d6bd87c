"""The registration of ../shared/docs/benchmark-protocol.md: before the main run, the design (tasks,
conditions, strategies and their parameters, n per cell, caps, seed sets, primary tests, pilot-chosen
values) is written to docs/preregistration.md; the run compares its own design with it and lists every
deviation."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from vla.protocol import (
    HELD_OUT_SEED_SETS,
    INITIAL_STATES,
    check_choices,
    check_disjoint,
    check_pilot_caps,
    check_uncensored,
)
from vla.report.context import policies_line
from vla.report.hypotheses import PAIR_TEST, PRIMARY_CELLS, TASK_TEST, unit_of_inference
from vla.utils.io import atomic_path

UNIT_WORDS = {
    "task": "a claim across tasks: tasks are the units the interval and the test resample",
    "pair": "pairs within cells are the units: the claim is about these tasks and states",
}

REGISTERED = (
    "experiment",
    "parts",
    "conditions",
    "horizons",
    "strategies",
    "primary",
    "choices",
    "unit_of_inference",
)


def design(grid: Mapping) -> dict:
    """What a registration fixes, from a grid.json-shaped mapping (the rest is bookkeeping). A design that
    names no unit of inference registered its tests over pairs (`unit_of_inference` came later), and a part
    that names no initial states ran sampled ones (`initial_states` came later too)."""
    fixed = {k: grid.get(k) for k in REGISTERED}
    fixed["unit_of_inference"] = unit_of_inference(grid)
    if isinstance(fixed.get("parts"), Mapping):
        fixed["parts"] = {
            name: {"initial_states": INITIAL_STATES[0], **part} if isinstance(part, Mapping) else part
            for name, part in fixed["parts"].items()
        }
    return json.loads(json.dumps(fixed, sort_keys=True))


def _test_line(spec: Mapping, unit: str) -> str:
    """One registered test in words: its comparison, statistic and cells."""
    cells = PRIMARY_CELLS[spec.get("cells", "task")]
    if unit == "task":
        return (
            f"- **{spec['name']}**: {spec['comparison']} (the mean over tasks of each task's paired "
            f"difference: {TASK_TEST}; per cell, {cells}, exact McNemar with Holm)"
        )
    return f"- **{spec['name']}**: {spec['comparison']} ({spec.get('test', PAIR_TEST)}, {cells})"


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
        f"Unit of inference: {d['unit_of_inference']} ({UNIT_WORDS[d['unit_of_inference']]}).",
        "",
        *[_test_line(p, d["unit_of_inference"]) for p in d["primary"] or []],
        "",
        f"## Design ({policies_line(grid, d['experiment'])})",
        "",
    ]
    for name, part in (d["parts"] or {}).items():
        lines.append(
            f"- part `{name}`: {', '.join(part['strategies'])} on {', '.join(part['tasks'])} under "
            f"{', '.join(part['conditions'])}; training seeds {part['train_seeds']} x noise seeds "
            f"{part['noise_seeds']} x {part['episodes']} initial states, seed set {part.get('seed_set')}"
        )
    held_out = sorted({p.get("seed_set") for p in (d["parts"] or {}).values()} & set(HELD_OUT_SEED_SETS))
    main = {n: p for n, p in (d["parts"] or {}).items() if p.get("seed_set") in held_out}
    if main:
        lines += [
            "",
            f"## Cells of the {' and '.join(held_out)} seed set(s) (each primary test averages over the "
            "cells of the report's seed set that ran both its arms)",
            "",
        ]
        for name, part in main.items():
            n = len(part["train_seeds"]) * len(part["noise_seeds"]) * part["episodes"]
            cells = [f"{t} / {c}" for c in part["conditions"] for t in part["tasks"]]
            lines.append(
                f"- `{name}` ({part.get('seed_set')}): {n} paired initial states per cell: {', '.join(cells)}"
            )
    choices = d.get("choices") or {}
    if choices:
        lines += ["", "## Chosen on the pilot states (vla.protocol.pilot_choices)", ""]
        for key, value in choices.items():
            lines.append(f"- {key}: {json.dumps(value, sort_keys=True)}")
    caps = grid.get("cap_check")
    if caps:
        lines += [
            "",
            "## Rollout caps against the pilot's successes",
            "",
            "Lengths in the steps the cap counts (a LIBERO episode's 10 wait steps included).",
            "",
            "| task | cap | median | longest | successes in the last 10% |",
        ]
        lines.append("|---|---|---|---|---|")
        lines += [
            f"| {t} | {c['cap']} | {c['median_success_length']:g} | {c['longest_success']} | "
            f"{c.get('near_cap', '—')} |"
            for t, c in sorted(caps.items())
        ]
    lines += ["", "```json", json.dumps(d, indent=1, sort_keys=True), "```", ""]
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))
    return path


def register(root: str | Path, record: dict, caps: Mapping[str, int], path: str | Path) -> tuple[Path, dict]:
    """The register path (`scripts/benchmark.py register=true`): refuse a grid record whose caps do not fit
    the pilot's successes, whose pilot has a success in the last 10% of its own cap (censored; both only
    for caps fitted to the pilot, not a grid's `fixed_caps`), whose choices are not the pilot's, or whose
    seed sets share an initial state; else write the registration.
    Returns its path and the distinct initial states per seed set."""
    fitted = not record.get("fixed_caps")  # LIBERO's caps are the suite's: reported, never refitted
    record["cap_check"] = check_pilot_caps(root, record["parts"], caps, strict=fitted)
    if fitted:
        check_uncensored(root, record["parts"], caps)
    check_choices(root, record)
    parts = record["parts"].values()
    distinct = check_disjoint(
        sorted({t for p in parts for t in p["tasks"]}),
        max(p["episodes"] for p in parts),
        sorted({s for p in parts for s in p["train_seeds"]}),
        sorted({s for p in parts for s in p["noise_seeds"]}),
    )
    return write_registration(record, path), distinct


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
