"""One constructor for every env kind: robosuite tasks and LIBERO tasks share one interface
(`reset(seed)`, `step`, `is_success`, `render_frame`, `get_state`, `instruction`, `action_dim`). The
config's kind builds its env (`vla.envs.config`): nothing here knows which simulators there are."""

from __future__ import annotations

from typing import Any

from vla.envs.base import Env
from vla.envs.config import env_config


def make_env(cfg: Any) -> Env:
    """The env of `cfg`: a kind's config, or its plain dict (`EnvConfig.to_dict()`, a Hydra node)."""
    return env_config(cfg).make()
