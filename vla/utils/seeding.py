"""Seeds derived from names, so that every strategy sees the same initial states."""

from __future__ import annotations

import hashlib


def derive_seed(*parts: object) -> int:
    """A stable 31-bit seed from any tuple of parts (task name, episode index, ...)."""
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def policy_noise_seed(episode_seed: int, noise_seed: int = 0) -> int:
    """The seed a strategy draws an episode's sampling noise from; noise seed 0 keeps the episode seed."""
    return episode_seed if noise_seed == 0 else derive_seed(episode_seed, "noise", noise_seed)
