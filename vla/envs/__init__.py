"""Env kinds (robosuite, LIBERO) behind one interface: their configs registered by name, the envs, task
facts, rendering set-up.

The exports load on first use (PEP 562): `import vla` configures GL through `vla.envs.rendering`, and
that must not import robosuite, so reading records or writing a report stays free of the simulator."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

_EXPORTS = {
    "EnvConfig": "vla.envs.config",
    "LiberoConfig": "vla.envs.config",
    "RobosuiteConfig": "vla.envs.config",
    "env_config": "vla.envs.config",
    "RobosuiteEnv": "vla.envs.robosuite_env",
    "TASKS": "vla.envs.tasks",
    "TaskSpec": "vla.envs.tasks",
    "get_task": "vla.envs.tasks",
}

__all__ = [
    "TASKS",
    "EnvConfig",
    "LiberoConfig",
    "RobosuiteConfig",
    "RobosuiteEnv",
    "TaskSpec",
    "env_config",
    "get_task",
]

if TYPE_CHECKING:
    from vla.envs.config import EnvConfig, LiberoConfig, RobosuiteConfig, env_config
    from vla.envs.robosuite_env import RobosuiteEnv
    from vla.envs.tasks import TASKS, TaskSpec, get_task


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'vla.envs' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
