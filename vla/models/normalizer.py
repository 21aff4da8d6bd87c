"""Normalization from dataset statistics, stored as buffers so it travels inside the checkpoint."""

from __future__ import annotations

from typing import ClassVar, Literal

import torch
from torch import Tensor, nn

NormMode = Literal["min_max", "mean_std"]


class Normalizer(nn.Module):
    """min_max maps [min, max] to [-1, 1]; mean_std standardizes. Constant dims pass through."""

    def __init__(self, dim: int, mode: NormMode = "min_max", eps: float = 1e-6) -> None:
        super().__init__()
        if mode not in ("min_max", "mean_std"):
            raise ValueError(f"normalization mode must be 'min_max' or 'mean_std', got {mode!r}")
        self.mode, self.eps = mode, eps
        self.register_buffer("offset", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))

    @torch.no_grad()
    def fit(self, data: Tensor) -> Normalizer:
        """Fit on samples [M, dim] (any leading shape is flattened)."""
        data = data.reshape(-1, data.shape[-1]).double()
        if data.shape[-1] != self.offset.numel():
            raise ValueError(
                f"normalizer expects dim {self.offset.numel()}, got data of shape {tuple(data.shape)}"
            )
        if self.mode == "min_max":
            lo, hi = data.min(0).values, data.max(0).values
            offset, scale = (hi + lo) / 2, (hi - lo) / 2
        else:
            offset, scale = data.mean(0), data.std(0)
        scale = torch.where(scale < self.eps, torch.ones_like(scale), scale)
        self.offset.copy_(offset.float())
        self.scale.copy_(scale.float())
        self.fitted.fill_(True)
        return self

    # how far from the offset, in scales, the training data reaches: exactly 1 for min_max; for mean_std,
    # 4 standard deviations, past which almost no training value lies
    EXTENT: ClassVar[dict[str, float]] = {"min_max": 1.0, "mean_std": 4.0}

    def bounds(self, margin: float) -> tuple[Tensor, Tensor]:
        """The raw range the training data spans, widened by `margin` of its half-width at each end."""
        self._check()
        half = self.scale * self.EXTENT[self.mode] * (1.0 + margin)
        return self.offset - half, self.offset + half

    def _check(self) -> None:
        if not bool(self.fitted):
            raise RuntimeError("normalizer used before fit(): statistics come from the training data")

    def normalize(self, x: Tensor) -> Tensor:
        self._check()
        return (x - self.offset) / self.scale

    def unnormalize(self, x: Tensor) -> Tensor:
        self._check()
        return x * self.scale + self.offset
