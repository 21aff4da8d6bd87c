"""Head registry: a config's `kind` picks the velocity network, so checkpoints can rebuild it."""

from __future__ import annotations

from collections.abc import Mapping

from torch import nn

from vla.models.groot_head import GrootActionHead, GrootHeadConfig
from vla.models.mlp_head import MLPHeadConfig, MLPVelocityNet
from vla.utils.config import build_dataclass, to_plain

HEADS = {"mlp": (MLPHeadConfig, MLPVelocityNet), "groot": (GrootHeadConfig, GrootActionHead)}
HeadConfig = MLPHeadConfig | GrootHeadConfig


def head_config(value, where: str = "model.policy.head") -> HeadConfig:
    value = to_plain(value)
    if isinstance(value, MLPHeadConfig | GrootHeadConfig):
        return value
    if value is None:
        return MLPHeadConfig()
    if not isinstance(value, Mapping):
        raise ValueError(f"config '{where}' must be a mapping with a 'kind' in {sorted(HEADS)}")
    kind = value.get("kind", "mlp")
    if kind not in HEADS:
        raise ValueError(f"config '{where}.kind' is {kind!r}; expected one of {sorted(HEADS)}")
    return build_dataclass(HEADS[kind][0], value, where)


def build_head(
    cfg: HeadConfig, state_dim: int, vl_dim: int | None, horizon: int, action_dim: int
) -> nn.Module:
    return HEADS[cfg.kind][1](cfg, state_dim, vl_dim, horizon, action_dim)
