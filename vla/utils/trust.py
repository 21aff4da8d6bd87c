"""Whether code that ships beside a model may run: the person at the command line decides, never a file.

A transformers folder can carry Python (`auto_map` in its config or tokenizer config) that
`trust_remote_code=True` imports and runs. A checkpoint's or a pretrained directory's config is a file
anyone can hand over, so no value stored in one can grant that: only `allow_remote_code=true` on the
command (which the scripts pass to `allow_remote_code`) does. An encoder config that asks for remote
code without that permission is refused before any library reads the model folder.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

_allowed = False


class RemoteCodeRefused(ValueError):
    """A model that needs its own Python code, asked for without the command-line permission."""


def allow_remote_code(allowed: bool) -> None:
    """Set by the scripts from the command line's `allow_remote_code` option (default false)."""
    if not isinstance(allowed, bool):
        raise ValueError(
            f"allow_remote_code must be true or false, got {allowed!r} ({type(allowed).__name__})"
        )
    global _allowed
    _allowed = allowed


def remote_code_allowed() -> bool:
    return _allowed


@contextlib.contextmanager
def remote_code_permission(allowed: bool) -> Iterator[None]:
    """`allow_remote_code` for the duration of a block (tests, and library callers who decide in code)."""
    before = _allowed
    allow_remote_code(allowed)
    try:
        yield
    finally:
        allow_remote_code(before)


def trust_remote_code(requested: bool, model: str, where: str) -> bool:
    """The `trust_remote_code` to pass to transformers for `model`: true only with the command's permission.

    `requested` is what the encoder config says the model needs; it never grants anything by itself."""
    if _allowed:
        return True
    if requested:
        raise RemoteCodeRefused(
            f"{where}.trust_remote_code is true for model {model!r}: it would import and run Python files "
            "from that model's folder. A config (and so any checkpoint or pretrained directory) cannot "
            "allow that; if you trust the model's code, pass allow_remote_code=true on the command line "
            "(or call vla.utils.trust.allow_remote_code(True)). Nothing was loaded."
        )
    return False


def permission_from_cli(cfg: Any) -> None:
    """Apply the command's `allow_remote_code` option (Hydra config key; absent means false)."""
    value = cfg.get("allow_remote_code", False) if hasattr(cfg, "get") else False
    allow_remote_code(value)
