"""Objects from `_target_` config nodes, with errors that name the key: shared by every job, and free of
Lightning, so that evaluating, serving and reporting start without importing it."""

from __future__ import annotations

from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig

import vla.utils.resolvers  # noqa: F401  (registers ${dirname:...})


def build(node: DictConfig, where: str, **kwargs):
    """`hydra.utils.instantiate` with an error that names the config key that failed."""
    try:
        return instantiate(node, _convert_="all", **kwargs)
    except InstantiationException as err:
        cause = err.__cause__ or err
        raise ValueError(f"config '{where}' could not be built: {cause}") from err
