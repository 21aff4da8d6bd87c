"""A small MLP velocity network for low-dimensional policies (the CPU baseline head)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from vla.models.embeddings import TimestepEncoder
from vla.models.flow_matching import timestep_buckets


@dataclass
class MLPHeadConfig:
    hidden_dim: int = 256
    num_layers: int = 3
    time_dim: int = 64
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.hidden_dim < 1 or self.num_layers < 1 or self.time_dim < 2:
            raise ValueError(f"MLPHeadConfig needs hidden_dim>=1, num_layers>=1, time_dim>=2; got {self}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"MLPHeadConfig.dropout must be in [0, 1), got {self.dropout}")


class MLPVelocityNet(nn.Module):
    """v(x_t, t | cond): the whole chunk is flattened, so every step sees every other step."""

    def __init__(self, cfg: MLPHeadConfig, cond_dim: int, horizon: int, action_dim: int) -> None:
        super().__init__()
        self.horizon, self.action_dim = horizon, action_dim
        self.time = TimestepEncoder(cfg.time_dim)
        in_dim = horizon * action_dim + cfg.time_dim + cond_dim
        layers: list[nn.Module] = []
        for i in range(cfg.num_layers):
            layers += [nn.Linear(in_dim if i == 0 else cfg.hidden_dim, cfg.hidden_dim), nn.Mish()]
            if cfg.dropout:
                layers.append(nn.Dropout(cfg.dropout))
        layers.append(nn.Linear(cfg.hidden_dim, horizon * action_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, x_t: Tensor, t: Tensor, cond: Tensor) -> Tensor:
        feats = torch.cat([x_t.flatten(1), self.time(timestep_buckets(t)), cond], dim=-1)
        return self.net(feats).view(-1, self.horizon, self.action_dim)
