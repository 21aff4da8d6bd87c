"""Seeds derived from names, so that every strategy sees the same initial states."""

from __future__ import annotations

import hashlib


def derive_seed(*parts: object) -> int:
    """A stable 31-bit seed from any tuple of parts (task name, episode index, ...)."""
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def episode_seeds(task: str, num_episodes: int, seed: int = 0) -> list[int]:
    """The initial-state seeds of an evaluation: a function of (task, index, seed) only. For a LIBERO
    task, seed `OFFICIAL_STATES_SEED` (-1) means its official init states 0..num_episodes-1."""
    from vla.envs.libero_tasks import NUM_OFFICIAL_STATES, OFFICIAL_STATES_SEED, is_libero, official_seed

    if seed == OFFICIAL_STATES_SEED:
        if not is_libero(task):
            raise ValueError(f"seed={seed} (official init states) is for LIBERO tasks only, not {task!r}")
        if num_episodes > NUM_OFFICIAL_STATES:
            raise ValueError(
                f"{task} has {NUM_OFFICIAL_STATES} official init states, {num_episodes} asked for"
            )
        return [official_seed(i) for i in range(num_episodes)]
    return [derive_seed("eval", task, seed, i) for i in range(num_episodes)]


def policy_noise_seed(episode_seed: int, noise_seed: int = 0) -> int:
    """The seed a strategy draws an episode's sampling noise from; noise seed 0 keeps the episode seed."""
    return episode_seed if noise_seed == 0 else derive_seed(episode_seed, "noise", noise_seed)
