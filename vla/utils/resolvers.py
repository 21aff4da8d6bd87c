"""OmegaConf resolvers used by the configs (registered on import of the entry points' modules)."""

from __future__ import annotations

import os

from omegaconf import OmegaConf


def register() -> None:
    if not OmegaConf.has_resolver("dirname"):
        OmegaConf.register_new_resolver("dirname", lambda path: os.path.dirname(str(path)))


register()
