"""The initial states of an evaluation as episode seeds: a function of (task, index, seed) only, so that
every strategy meets the same states. An env family, not a utility, knows which tasks have official
states (LIBERO's), so this lives with the envs."""

from __future__ import annotations

from vla.envs.libero_tasks import NUM_OFFICIAL_STATES, OFFICIAL_STATES_SEED, is_libero, official_seed
from vla.utils.seeding import derive_seed


def episode_seeds(task: str, num_episodes: int, seed: int = 0) -> list[int]:
    """The initial-state seeds of an evaluation: a function of (task, index, seed) only. For a LIBERO
    task, seed `OFFICIAL_STATES_SEED` (-1) means its official init states 0..num_episodes-1."""
    if seed == OFFICIAL_STATES_SEED:
        if not is_libero(task):
            raise ValueError(f"seed={seed} (official init states) is for LIBERO tasks only, not {task!r}")
        if num_episodes > NUM_OFFICIAL_STATES:
            raise ValueError(
                f"{task} has {NUM_OFFICIAL_STATES} official init states, {num_episodes} asked for"
            )
        return [official_seed(i) for i in range(num_episodes)]
    return [derive_seed("eval", task, seed, i) for i in range(num_episodes)]
