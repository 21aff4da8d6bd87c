"""Typed configs from plain mappings, failing at start-up with the key that is wrong."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")
CAP_MEANING = "the rollout cap; horizon is the chunk length"  # what `horizon` meant where it is max_steps now


def refuse_renamed(
    keys: Iterable[str],
    renamed: Mapping[str, tuple[str, str]],
    where: str,
    join: Callable[[str, str], str] = lambda where, key: f"{where}.{key}",
) -> None:
    """A key that was renamed (`renamed`: old -> (new, what it means)) is refused with the name it has now,
    both as `join(where, ...)` spells them."""
    for key in keys:
        if key in renamed:
            new, meaning = renamed[key]
            raise ValueError(f"{where}: {join(where, key)!r} is now {join(where, new)!r} ({meaning})")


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
    """`cls(**value)` for a mapping (an instance passes through); unknown keys name `where`. A class that
    defines its own `from_config(value, where)` (a registry's base, `vla.envs.config.EnvConfig`, whose
    value names the subclass) is built by it."""
    if isinstance(value, cls):
        return value
    if "from_config" in vars(cls):
        return cls.from_config(value, where)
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
    fields = {k: v for k, v in value.items() if k != "_target_"}
    check_field_types(cls, fields, where)
    return cls(**fields)


def check_field_types(cls: type, values: Mapping[str, Any], where: str) -> None:
    """Each value against its field's annotation, so `num_demos=abc` fails here, naming the key, instead of
    deep inside the code that first uses it. Annotations this does not understand are not checked."""
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # an annotation that cannot be resolved here: leave it to the dataclass
        return
    for name, value in values.items():
        hint = hints.get(name)
        if hint is not None and not _matches(value, hint):
            raise ValueError(
                f"config '{where}.{name}' must be {_describe(hint)}, got {value!r} ({type(value).__name__})"
            )


def _matches(value: Any, hint: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any or isinstance(hint, TypeVar):
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, arg) for arg in args)
    if origin is typing.Literal:
        return value in args
    if hint is type(None):
        return value is None
    if hint is bool:
        return isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin in (list, tuple, set, frozenset) or hint in (list, tuple):
        if not isinstance(value, list | tuple):
            return False
        if origin is tuple and args and args[-1] is not Ellipsis:
            return len(value) == len(args) and all(_matches(v, a) for v, a in zip(value, args, strict=True))
        inner = args[0] if args else Any
        return all(_matches(v, inner) for v in value)
    if origin is dict or hint is dict:
        return isinstance(value, Mapping)
    if dataclasses.is_dataclass(hint):
        return isinstance(value, hint | Mapping)
    return True  # a type this check does not model (a class, a callable): the constructor decides


def _describe(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if hint is type(None):
        return "null"
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is not None:
        inner = f" of {_describe(args[0])}" if args and args[0] is not Ellipsis else ""
        return origin.__name__ + inner
    return getattr(hint, "__name__", str(hint))


def positive_int(value: Any, key: str, minimum: int = 1) -> int:
    """`value` as a whole number >= minimum; zero or negative is an error, never 'unset'."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{key} must be a whole number >= {minimum}, got {value!r} ({type(value).__name__})")
    return value
