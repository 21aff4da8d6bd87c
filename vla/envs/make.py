"""One constructor for every env family: robosuite tasks and LIBERO tasks share one interface
(`reset(seed)`, `step`, `is_success`, `render_frame`, `get_state`, `instruction`, `action_dim`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from vla.envs.libero_tasks import is_libero
from vla.envs.robosuite_env import EnvConfig, RobosuiteEnv

if TYPE_CHECKING:
    from vla.envs.libero import LiberoEnv


def make_env(cfg: EnvConfig) -> RobosuiteEnv | LiberoEnv:
    if is_libero(cfg.task):
        from vla.envs.libero import LiberoEnv

        return LiberoEnv(cfg)
    return RobosuiteEnv(cfg)
