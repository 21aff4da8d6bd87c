"""Per-embodiment weight banks, chosen per batch row by embodiment id (GR00T's CategorySpecific*)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class EmbodimentLinear(nn.Module):
    def __init__(self, num_embodiments: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        bound = 1 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(num_embodiments, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.zeros(num_embodiments, out_dim))

    def forward(self, x: Tensor, embodiment: Tensor) -> Tensor:
        """x [B, ..., in] with embodiment ids [B] -> [B, ..., out]."""
        if self.weight.shape[0] == 1:  # one embodiment: a plain matmul, no gather
            return x @ self.weight[0] + self.bias[0]
        w, b = self.weight[embodiment], self.bias[embodiment]
        shape = x.shape
        out = torch.bmm(x.reshape(shape[0], -1, shape[-1]), w) + b[:, None]
        return out.reshape(*shape[:-1], w.shape[-1])


class EmbodimentMLP(nn.Module):
    def __init__(self, num_embodiments: int, in_dim: int, hidden_dim: int, out_dim: int) -> None:
        super().__init__()
        self.layer1 = EmbodimentLinear(num_embodiments, in_dim, hidden_dim)
        self.layer2 = EmbodimentLinear(num_embodiments, hidden_dim, out_dim)

    def forward(self, x: Tensor, embodiment: Tensor) -> Tensor:
        return self.layer2(F.relu(self.layer1(x, embodiment)), embodiment)
