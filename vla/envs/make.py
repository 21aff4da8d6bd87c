"""One constructor for every env family: robosuite tasks and LIBERO tasks share one interface
(`reset(seed)`, `step`, `is_success`, `render_frame`, `get_state`, `instruction`, `action_dim`)."""

from __future__ import annotations

from vla.envs.base import Env
from vla.envs.libero_tasks import is_libero
from vla.envs.robosuite_env import EnvConfig, RobosuiteEnv


def make_env(cfg: EnvConfig) -> Env:
    if is_libero(cfg.task):
        from vla.envs.libero import LiberoEnv

        return LiberoEnv(cfg)
    return RobosuiteEnv(cfg)
