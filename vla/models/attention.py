"""Attention and transformer blocks of the GR00T N1.5-style DiT.

Cross-attention folds the N candidate samples of one observation into the query sequence, so the
keys and values of the VL tokens are projected once per observation and shared by all N samples:
attention of each query is independent of the other queries, so this is exact.
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int, kv_dim: int | None = None, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"attention width {dim} is not divisible by num_heads={num_heads}")
        self.num_heads, self.head_dim, self.dropout = num_heads, dim // num_heads, dropout
        self.to_q = nn.Linear(dim, dim)
        self.to_k = nn.Linear(kv_dim or dim, dim)
        self.to_v = nn.Linear(kv_dim or dim, dim)
        self.to_out = nn.Linear(dim, dim)

    def _split(self, x: Tensor) -> Tensor:  # [B, S, dim] -> [B, heads, S, d]
        return x.unflatten(-1, (self.num_heads, self.head_dim)).transpose(1, 2)

    def project_kv(self, context: Tensor) -> tuple[Tensor, Tensor]:
        return self._split(self.to_k(context)), self._split(self.to_v(context))

    def forward(
        self,
        x: Tensor,
        kv: tuple[Tensor, Tensor] | None = None,
        kv_mask: Tensor | None = None,
        num_samples: int = 1,
    ) -> Tensor:
        """x [B*N, S, dim]; kv precomputed from a context [B, heads, T, d], or None for self-attention
        (then `kv_mask` [B, S] masks x's own padded tokens)."""
        p = self.dropout if self.training else 0.0
        q = self._split(self.to_q(x))
        mask = None if kv_mask is None else kv_mask[:, None, None, :]
        if kv is None:
            out = F.scaled_dot_product_attention(q, *self.project_kv(x), attn_mask=mask, dropout_p=p)
        else:
            bn, h, s, d = q.shape
            q = (
                q.view(bn // num_samples, num_samples, h, s, d)
                .transpose(1, 2)
                .reshape(-1, h, num_samples * s, d)
            )
            out = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=mask, dropout_p=p)
            out = out.view(-1, h, num_samples, s, d).transpose(1, 2).reshape(bn, h, s, d)
        return self.to_out(out.transpose(1, 2).flatten(2))


class FeedForward(nn.Module):
    def __init__(self, dim: int, mult: int = 4, dropout: float = 0.0) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(dim, dim * mult),
            nn.GELU(approximate="tanh"),
            nn.Dropout(dropout),
            nn.Linear(dim * mult, dim),
            nn.Dropout(dropout),
        )

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class AdaLayerNorm(nn.Module):
    """LayerNorm whose scale and shift come from the flow-timestep embedding (DiT's adaLN)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False)
        self.linear = nn.Linear(dim, 2 * dim)

    def forward(self, x: Tensor, temb: Tensor) -> Tensor:
        scale, shift = self.linear(F.silu(temb)).chunk(2, dim=-1)
        return self.norm(x) * (1 + scale[:, None]) + shift[:, None]


class DiTBlock(nn.Module):
    """adaLN -> attention (cross to VL tokens or self) -> residual -> LayerNorm -> MLP -> residual."""

    def __init__(self, dim: int, num_heads: int, cross: bool, dropout: float = 0.0) -> None:
        super().__init__()
        self.cross = cross
        self.norm1 = AdaLayerNorm(dim)
        self.attn = Attention(dim, num_heads, dropout=dropout)
        self.norm3 = nn.LayerNorm(dim)
        self.ff = FeedForward(dim, dropout=dropout)

    def forward(self, x: Tensor, temb: Tensor, kv=None, kv_mask=None, num_samples: int = 1) -> Tensor:
        h = self.norm1(x, temb)
        x = x + (self.attn(h, kv, kv_mask, num_samples) if self.cross else self.attn(h))
        return x + self.ff(self.norm3(x))


class TransformerBlock(nn.Module):
    """Pre-norm self-attention block: the trainable adapter over the frozen VL tokens."""

    def __init__(self, dim: int, num_heads: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = Attention(dim, num_heads, dropout=dropout)
        self.ff = FeedForward(dim, dropout=dropout)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        x = x + self.attn(self.norm1(x), kv_mask=mask)
        return x + self.ff(self.norm2(x))


def expand_samples(x: Tensor, num_samples: int) -> Tensor:
    """[B, ...] -> [B*N, ...], rows of one observation adjacent (the layout the cross-attention folds)."""
    return x.repeat_interleave(num_samples, dim=0) if num_samples > 1 else x
