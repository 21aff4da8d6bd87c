"""What a LIBERO task's BDDL file says, read as text (no simulator): its objects and fixtures with their
categories, and its goal as predicates.

The scene layout (`vla.envs.libero_scene`) is built from the objects of every task of a suite; the scripted
experts (`vla.data.experts`) plan from a task's goal. Nothing here reaches the policy's state.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

# the surfaces a scene stands on: never manipulated, never in the state
SUPPORTS = ("table", "floor")


@dataclass(frozen=True)
class Instance:
    name: str  # e.g. akita_black_bowl_1: the prefix of its observation keys and joints
    category: str  # e.g. akita_black_bowl
    fixture: bool


@dataclass(frozen=True)
class Predicate:
    """One conjunct of a goal: `(On akita_black_bowl_1 plate_1)` is Predicate("on", ("akita_black_bowl_1",
    "plate_1"))."""

    name: str
    args: tuple[str, ...]


class BddlError(ValueError):
    """A BDDL file this reader cannot read: names the file and the block."""


def _block(text: str, name: str, path: str) -> str:
    start = text.find(f"(:{name}")
    if start < 0:
        raise BddlError(f"{path}: no (:{name} ...) block")
    depth, i = 0, start
    while i < len(text):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if depth == 0:
            return text[start + len(name) + 2 : i]
        i += 1
    raise BddlError(f"{path}: the (:{name} ...) block is not closed")


def _declarations(body: str, fixture: bool, path: str) -> list[Instance]:
    out = []
    for line in (s.strip() for s in body.strip().splitlines()):
        if not line:
            continue
        names, sep, category = line.partition(" - ")
        if not sep or not names.split() or not category.strip():
            raise BddlError(f"{path}: a declaration {line!r}, expected 'name [name ...] - category'")
        out += [Instance(n, category.strip(), fixture) for n in names.split()]
    return out


@cache
def read_bddl(path: str) -> tuple[tuple[Instance, ...], tuple[Predicate, ...]]:
    """(the instances the scene declares, without its supports; the goal's conjuncts)."""
    text = Path(path).read_text()
    instances = [
        *_declarations(_block(text, "fixtures", path), True, path),
        *_declarations(_block(text, "objects", path), False, path),
    ]
    kept = tuple(i for i in instances if not any(s in i.category for s in SUPPORTS))
    goal = _block(text, "goal", path)
    predicates = tuple(
        Predicate(name.lower(), tuple(args.split()))
        for name, args in re.findall(r"\((\w+)\s+([^()]+?)\)", goal)
        if name.lower() != "and"
    )
    if not predicates:
        raise BddlError(f"{path}: the goal {' '.join(goal.split())!r} holds no predicate")
    return kept, predicates
