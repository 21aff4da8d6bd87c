"""A small MLP velocity network: the CPU baseline head for low-dimensional policies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

from vla.models.attention import expand_samples
from vla.models.embeddings import TimestepEncoder
from vla.models.flow_matching import timestep_buckets
from vla.utils.limits import MAX_LAYERS, MAX_WIDTH, check_count


@dataclass
class MLPHeadConfig:
    kind: Literal["mlp"] = "mlp"
    hidden_dim: int = 256
    num_layers: int = 3
    time_dim: int = 64
    dropout: float = 0.0

    def __post_init__(self) -> None:
        check_count("MLPHeadConfig", "hidden_dim", self.hidden_dim, MAX_WIDTH)
        check_count("MLPHeadConfig", "num_layers", self.num_layers, MAX_LAYERS)
        check_count("MLPHeadConfig", "time_dim", self.time_dim, MAX_WIDTH, minimum=2)
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"MLPHeadConfig.dropout must be in [0, 1), got {self.dropout}")


class MLPVelocityNet(nn.Module):
    """v(x_t, t | state, pooled VL tokens): the chunk is flattened, so every step sees every other."""

    def __init__(
        self, cfg: MLPHeadConfig, state_dim: int, vl_dim: int | None, horizon: int, action_dim: int
    ) -> None:
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.time = TimestepEncoder(cfg.time_dim)
        cond_dim = state_dim + (vl_dim or 0)
        in_dim = horizon * action_dim + cfg.time_dim + cond_dim
        layers: list[nn.Module] = []
        for i in range(cfg.num_layers):
            layers += [nn.Linear(in_dim if i == 0 else cfg.hidden_dim, cfg.hidden_dim), nn.Mish()]
            if cfg.dropout:
                layers.append(nn.Dropout(cfg.dropout))
        layers.append(nn.Linear(cfg.hidden_dim, horizon * action_dim))
        self.net = nn.Sequential(*layers)
        self.uses_vl = bool(vl_dim)

    def prepare(
        self,
        state: Tensor,
        vl_tokens: Tensor | None = None,
        vl_mask: Tensor | None = None,
        embodiment: Tensor | None = None,
    ) -> Tensor:
        if not self.uses_vl:
            return state
        if vl_tokens is None:
            raise ValueError("this head was built with a VL encoder: vl_tokens [B, T, C] are required")
        weights = torch.ones(vl_tokens.shape[:2], device=state.device) if vl_mask is None else vl_mask.float()
        pooled = (vl_tokens.float() * weights[..., None]).sum(1) / weights.sum(1, keepdim=True).clamp_min(1.0)
        return torch.cat([state, pooled], dim=-1)

    def velocity(self, x_t: Tensor, t: Tensor, ctx: Tensor) -> Tensor:
        """x_t [B, N, H, D], t [B*N] -> velocity [B, N, H, D]."""
        batch, num_samples = x_t.shape[:2]
        cond = expand_samples(ctx, num_samples)
        feats = torch.cat([x_t.flatten(0, 1).flatten(1), self.time(timestep_buckets(t)), cond], dim=-1)
        return self.net(feats).view(batch, num_samples, self.horizon, self.action_dim)
