"""Typed configs from plain mappings, failing at start-up with the key that is wrong."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def to_plain(value: Any) -> Any:
    """OmegaConf containers to plain dicts/lists (resolving interpolations); anything else unchanged."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
    except ImportError:  # pragma: no cover
        return value
    if isinstance(value, DictConfig | ListConfig):
        return OmegaConf.to_container(value, resolve=True)
    return value


def build_dataclass(cls: type[T], value: Any, where: str) -> T:
    """`cls(**value)` for a mapping (an instance passes through); unknown keys name `where`."""
    if isinstance(value, cls):
        return value
    value = to_plain(value)
    if value is None:
        return cls()
    if not isinstance(value, Mapping):
        raise ValueError(
            f"config '{where}' must be a mapping of {cls.__name__} fields, got {type(value).__name__}"
        )
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(value) - names - {"_target_"})
    if unknown:
        raise ValueError(
            f"config '{where}' has unknown key(s) {unknown}; {cls.__name__} accepts {sorted(names)}"
        )
    return cls(**{k: v for k, v in value.items() if k != "_target_"})
