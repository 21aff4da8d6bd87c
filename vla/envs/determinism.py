"""Whether an env's start is a pure function of its seed: the claim every paired comparison rests on.

A start is the simulator after `reset(seed)` (the LIBERO wait steps included): MuJoCo's full integration
state (`mjSTATE_INTEGRATION`: time, qpos, qvel, act, the solver's warm start, ctrl, applied forces, mocap,
equality flags, userdata, plugin state) together with the model's body poses (LIBERO places its fixtures
by writing `model.body_pos` / `body_quat`, which no data state holds), and the observation. Two starts
are compared bit for bit; the size of a difference is reported to say how far apart they are.

Used by `tests/envs/test_reset_determinism.py` and `scripts/check_reset_determinism.py`; written against
the env interface alone (`reset`, and `env.env.sim`, robosuite's MjSim that both env kinds hold), so that
the script also runs on code from before the fix.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vla.utils.io import atomic_path


@dataclass(frozen=True)
class Start:
    """What an episode begins from: the simulator's full state and the observation `reset` returned."""

    state: np.ndarray
    obs: dict[str, np.ndarray]


def full_state(sim) -> np.ndarray:
    """MuJoCo's integration state of a robosuite MjSim, then the model's body positions and quaternions."""
    import mujoco

    model, data = sim.model._model, sim.data._data
    spec = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    out = np.empty(mujoco.mj_stateSize(model, spec), dtype=np.float64)
    mujoco.mj_getState(model, data, out, spec)
    return np.concatenate([out, model.body_pos.ravel(), model.body_quat.ravel()])


def start_of(env, seed: int) -> Start:
    """Reset `env` to `seed` and capture the start (copies: later steps do not change it)."""
    obs = env.reset(seed)
    return Start(full_state(env.env.sim), {key: np.array(value) for key, value in obs.items()})


def starts_in_order(env, seeds: Iterable[int]) -> dict[int, Start]:
    """Reset one env to each seed in turn, each right after the one before (as an evaluation's env does)."""
    return {seed: start_of(env, seed) for seed in seeds}


def difference(a: Start, b: Start) -> float:
    """0.0 when two starts are bit-identical, else the largest absolute difference over the state and
    every observation key (at least the smallest positive float, so that -0.0 against 0.0 still shows;
    inf when their shapes or keys differ)."""
    if a.obs.keys() != b.obs.keys():
        return float("inf")
    return max(_gap(x, y) for x, y in [(a.state, b.state)] + [(a.obs[key], b.obs[key]) for key in a.obs])


def _gap(x: np.ndarray, y: np.ndarray) -> float:
    if x.shape != y.shape or x.dtype != y.dtype:
        return float("inf")
    if x.tobytes() == y.tobytes():
        return 0.0
    gap = np.abs(x.astype(np.float64) - y.astype(np.float64))
    return max(float(np.nanmax(gap)) if not np.isnan(gap).all() else float("inf"), np.finfo(float).tiny)


def order_differences(make_env: Callable[[], object], seeds: Sequence[int]) -> dict[int, float]:
    """Two fresh envs reset to the same seeds, one in the given order, one in reverse: each seed's
    difference between the two starts (all 0.0 when a start depends on its seed alone)."""
    first, second = make_env(), make_env()
    try:
        forward = starts_in_order(first, seeds)
        backward = starts_in_order(second, list(reversed(seeds)))
    finally:
        first.close()
        second.close()
    return {seed: difference(forward[seed], backward[seed]) for seed in seeds}


def differing(a: dict[int, Start], b: dict[int, Start]) -> dict[int, float]:
    """The keys whose starts are not bit-identical in `a` and `b`, with their difference."""
    if a.keys() != b.keys():
        raise ValueError(f"the two sets of starts have different seeds: {sorted(a)} vs {sorted(b)}")
    gaps = {seed: difference(a[seed], b[seed]) for seed in a}
    return {seed: gap for seed, gap in gaps.items() if gap != 0.0}


# --- starts as data files (one run of the old code, one of the new) --------------------------------
def save_starts(path: str | Path, starts: dict[str, dict[int, Start]]) -> None:
    """{task: {seed: Start}} as one .npz of plain arrays (keys `task|seed|state`, `task|seed|obs|key`)."""
    arrays = {}
    for task, by_seed in starts.items():
        for seed, start in by_seed.items():
            arrays[f"{task}|{seed}|state"] = start.state
            arrays.update({f"{task}|{seed}|obs|{key}": value for key, value in start.obs.items()})
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)


def load_starts(path: str | Path) -> dict[str, dict[int, Start]]:
    """What `save_starts` wrote; arrays only (no pickled objects are read)."""
    states: dict[str, dict[int, np.ndarray]] = {}
    observations: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    with np.load(path, allow_pickle=False) as npz:
        for name in npz.files:
            parts = name.split("|")
            if len(parts) < 3 or not parts[1].lstrip("-").isdigit():
                raise ValueError(f"{path}: entry {name!r} is not task|seed|state or task|seed|obs|key")
            task, seed = parts[0], int(parts[1])
            if parts[2:] == ["state"]:
                states.setdefault(task, {})[seed] = npz[name]
            elif parts[2] == "obs" and len(parts) == 4:
                observations.setdefault((task, seed), {})[parts[3]] = npz[name]
            else:
                raise ValueError(f"{path}: entry {name!r} is not task|seed|state or task|seed|obs|key")
    return {
        task: {seed: Start(state, observations.get((task, seed), {})) for seed, state in by_seed.items()}
        for task, by_seed in states.items()
    }


# --- official LIBERO states in an evaluation's order -----------------------------------------------
def official_starts(task: str, count: int, reverse: bool = False) -> dict[int, Start]:
    """Official init states 0..count-1 of a LIBERO task in one fresh env, each reset right after the one
    before: the order a worker meets them in (`vla.eval.rollout` hands a worker the next seed of the
    list when its episode ends), keyed by the episode seed; `reverse` resets them count-1..0 instead."""
    from vla.envs.config import LiberoConfig
    from vla.envs.libero_tasks import official_seed

    seeds = [official_seed(i) for i in range(count)]
    env = LiberoConfig(task=task).make()
    try:
        return starts_in_order(env, list(reversed(seeds)) if reverse else seeds)
    finally:
        env.close()


@dataclass(frozen=True)
class Row:
    """One task's comparison: the official state indices whose starts differ, the largest difference
    over the whole start, and over its (time, qpos, qvel) head alone when its size is known."""

    task: str
    indices: list[int]
    largest: float
    largest_in_state: float | None


def difference_rows(
    a: dict[str, dict[int, Start]],
    b: dict[str, dict[int, Start]],
    state_sizes: Mapping[str, int] | None = None,
) -> list[Row]:
    """A Row for every task of `a`, which `b` must hold with the same seeds. `state_sizes[task]` is the
    length of the task's (time, qpos, qvel), which leads MuJoCo's integration state."""
    from vla.envs.libero_tasks import official_index

    missing = sorted(set(a) - set(b))
    if missing:
        raise ValueError(f"the second set of starts has no task {missing}")
    rows = []
    for task in a:
        gaps = differing(a[task], b[task])
        indices = sorted(index for index in map(official_index, gaps) if index is not None)
        size = None if state_sizes is None else state_sizes[task]
        in_state = None
        if size is not None:
            in_state = max(
                (_gap(a[task][s].state[:size], b[task][s].state[:size]) for s in gaps), default=0.0
            )
        rows.append(Row(task, indices, max(gaps.values(), default=0.0), in_state))
    return rows


def format_rows(rows: list[Row], count: int) -> str:
    """A markdown table: task, the states that differ (of `count`), their largest differences."""
    lines = [
        "| task | states differing | which (indices) | max abs difference: (time, qpos, qvel) | "
        "whole start (+ solver warm start, body poses, observation) |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        which = ", ".join(map(str, row.indices)) or "-"
        in_state = "-" if row.largest_in_state is None else f"{row.largest_in_state:.3g}"
        lines.append(
            f"| {row.task} | {len(row.indices)} / {count} | {which} | {in_state} | {row.largest:.3g} |"
        )
    return "\n".join(lines)
