"""The action head of GR00T N1.5, with every dimension from config.

VL tokens -> trainable projection, LayerNorm and a small self-attention adapter; the noisy action
chunk -> action encoder (with the flow timestep); the state -> state encoder. The DiT runs over
[state token, learned future tokens, action tokens (+ position embedding)], with adaLN from the
flow timestep, even blocks cross-attending to the VL tokens and odd blocks self-attending; the
action decoder reads the velocity off the action tokens. State and action are padded to
max_state_dim / max_action_dim; the policy masks the padded dims out of the loss.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vla.models.attention import DiTBlock, TransformerBlock, expand_samples
from vla.models.embeddings import TimestepEncoder, sinusoidal_embedding
from vla.models.embodiment import EmbodimentLinear, EmbodimentMLP
from vla.models.flow_matching import timestep_buckets
from vla.utils.limits import MAX_EMBODIMENTS, MAX_HEADS, MAX_LAYERS, MAX_TOKENS, MAX_WIDTH, check_count


@dataclass
class GrootHeadConfig:
    """Defaults sized for a CPU; `configs/model/groot_n15.yaml` has the released dimensions."""

    kind: Literal["groot"] = "groot"
    hidden_dim: int = 256  # DiT width (GR00T N1.5: 1536 = 32 heads x 48)
    num_layers: int = 4  # GR00T: 16
    num_heads: int = 4  # GR00T: 32
    dropout: float = 0.0  # GR00T: 0.2
    output_dim: int = 256  # DiT output projection (GR00T: 1024)
    encoder_hidden_dim: int = 256  # state/action encoder and decoder hidden width (GR00T: 1024)
    vl_adapter_layers: int = 1  # self-attention layers over the VL tokens (GR00T: 4)
    vl_adapter_heads: int = 4
    num_future_tokens: int = 8  # GR00T: 32
    max_state_dim: int = 64
    max_action_dim: int = 32
    num_embodiments: int = 1  # GR00T: 32
    max_seq_len: int = 1024
    interleave_self_attention: bool = True
    # a learned embedding per VL token position, added after the projection. GR00T's backbone tokens carry
    # their position inside them (ViT); a CNN's pooled and spatial tokens do not, so without it the head
    # sees a set and cannot tell which camera or which cell a feature came from. Off: GR00T's head
    vl_position_embedding: bool = False

    def __post_init__(self) -> None:
        for name, maximum, minimum in (
            ("hidden_dim", MAX_WIDTH, 1),
            ("num_layers", MAX_LAYERS, 1),
            ("num_heads", MAX_HEADS, 1),
            ("output_dim", MAX_WIDTH, 1),
            ("encoder_hidden_dim", MAX_WIDTH, 1),
            ("vl_adapter_layers", MAX_LAYERS, 0),
            ("vl_adapter_heads", MAX_HEADS, 1),
            ("num_future_tokens", MAX_TOKENS, 0),
            ("max_state_dim", MAX_WIDTH, 1),
            ("max_action_dim", MAX_WIDTH, 1),
            ("num_embodiments", MAX_EMBODIMENTS, 1),
            ("max_seq_len", MAX_TOKENS, 1),
        ):
            check_count("GrootHeadConfig", name, getattr(self, name), maximum, minimum)
        if self.hidden_dim % self.num_heads or self.hidden_dim % self.vl_adapter_heads:
            raise ValueError(
                f"GrootHeadConfig.hidden_dim={self.hidden_dim} must be divisible by num_heads={self.num_heads} "
                f"and vl_adapter_heads={self.vl_adapter_heads}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"GrootHeadConfig.dropout must be in [0, 1), got {self.dropout}")


class HeadContext(NamedTuple):
    """What one observation contributes, computed once and shared by all N samples."""

    state: Tensor  # [B, 1, hidden] state token
    kv: list  # per DiT block: (k, v) of the VL tokens for cross blocks, None for self blocks
    vl_mask: Tensor | None  # [B, T]
    embodiment: Tensor  # [B]


def distinct_rows(tokens: Tensor, mask: Tensor | None) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """The distinct rows of a batch's VL tokens (and masks), and each row's index among them; `None` for
    the index when no row repeats.

    Cached instruction tokens repeat across a batch: a low-dim LIBERO batch of 256 frames holds at most
    its suite's 10 instructions. The adapter and the cross-attention keys and values then run once per
    instruction instead of once per frame. The rows are compared exactly, so the result is the same
    computation (up to the last bits that a matmul's batch size may change).
    """
    flat = tokens.flatten(1)
    if mask is not None:
        flat = torch.cat([flat, mask.to(flat.dtype)], dim=1)
    unique, rows = torch.unique(flat, dim=0, return_inverse=True)
    if len(unique) == len(flat):
        return tokens, mask, None
    first = torch.full((len(unique),), len(flat), dtype=torch.long, device=rows.device)
    first.scatter_reduce_(0, rows, torch.arange(len(flat), device=rows.device), reduce="amin")
    return tokens[first], None if mask is None else mask[first], rows


class ActionEncoder(nn.Module):
    """W1 on actions, concatenated with the sinusoidal flow-timestep encoding, then W2 (swish) and W3."""

    def __init__(self, num_embodiments: int, action_dim: int, dim: int) -> None:
        super().__init__()
        self.dim = dim
        self.w1 = EmbodimentLinear(num_embodiments, action_dim, dim)
        self.w2 = EmbodimentLinear(num_embodiments, 2 * dim, dim)
        self.w3 = EmbodimentLinear(num_embodiments, dim, dim)

    def forward(self, actions: Tensor, buckets: Tensor, embodiment: Tensor) -> Tensor:
        tau = sinusoidal_embedding(buckets, self.dim)[:, None].expand(-1, actions.shape[1], -1)
        x = torch.cat([self.w1(actions, embodiment), tau.to(actions.dtype)], dim=-1)
        return self.w3(F.silu(self.w2(x, embodiment)), embodiment)


class GrootActionHead(nn.Module):
    def __init__(
        self, cfg: GrootHeadConfig, state_dim: int, vl_dim: int | None, horizon: int, action_dim: int
    ) -> None:
        super().__init__()
        for name, dim, maximum in (
            ("state", state_dim, cfg.max_state_dim),
            ("action", action_dim, cfg.max_action_dim),
        ):
            if dim > maximum:
                raise ValueError(
                    f"the data's {name} is {dim} wide, more than the head's max_{name}_dim={maximum}: "
                    f"set model.policy.head.max_{name}_dim to {dim} or more"
                )
        if horizon + cfg.num_future_tokens + 1 > cfg.max_seq_len:
            raise ValueError(f"horizon {horizon} + future tokens exceed max_seq_len={cfg.max_seq_len}")
        d, e = cfg.hidden_dim, cfg.num_embodiments
        self.cfg, self.horizon, self.action_dim, self.state_dim = cfg, horizon, action_dim, state_dim
        self.vl_proj = nn.Linear(vl_dim, d) if vl_dim else None
        self.vl_positions = (
            nn.Parameter(torch.randn(1, cfg.max_seq_len, d) * 0.02)
            if vl_dim and cfg.vl_position_embedding
            else None
        )
        self.null_token = nn.Parameter(torch.zeros(1, 1, d)) if not vl_dim else None  # no encoder: one token
        self.vl_norm = nn.LayerNorm(d)
        self.vl_adapter = nn.ModuleList(
            TransformerBlock(d, cfg.vl_adapter_heads, cfg.dropout) for _ in range(cfg.vl_adapter_layers)
        )
        self.state_encoder = EmbodimentMLP(e, cfg.max_state_dim, cfg.encoder_hidden_dim, d)
        self.action_encoder = ActionEncoder(e, cfg.max_action_dim, d)
        self.future_tokens = nn.Parameter(torch.randn(1, cfg.num_future_tokens, d) * 0.02)
        self.position_embedding = nn.Embedding(cfg.max_seq_len, d)
        self.timestep_encoder = TimestepEncoder(d)
        self.blocks = nn.ModuleList(
            DiTBlock(
                d,
                cfg.num_heads,
                cross=not (cfg.interleave_self_attention and i % 2 == 1),
                dropout=cfg.dropout,
            )
            for i in range(cfg.num_layers)
        )
        self.norm_out = nn.LayerNorm(d, elementwise_affine=False)
        self.proj_out_1 = nn.Linear(d, 2 * d)
        self.proj_out_2 = nn.Linear(d, cfg.output_dim)
        self.action_decoder = EmbodimentMLP(e, cfg.output_dim, cfg.encoder_hidden_dim, cfg.max_action_dim)

    def prepare(
        self,
        state: Tensor,
        vl_tokens: Tensor | None = None,
        vl_mask: Tensor | None = None,
        embodiment: Tensor | None = None,
    ) -> HeadContext:
        """Encode state and VL tokens once per observation; project cross-attention keys/values."""
        batch = state.shape[0]
        embodiment = (
            torch.zeros(batch, dtype=torch.long, device=state.device) if embodiment is None else embodiment
        )
        rows = None
        if self.vl_proj is not None:
            if vl_tokens is None:
                raise ValueError("this head was built with a VL encoder: vl_tokens [B, T, C] are required")
            if self.training:
                vl_tokens, vl_mask, rows = distinct_rows(vl_tokens, vl_mask)
            vl = self.vl_proj(vl_tokens.to(self.vl_proj.weight.dtype))
            if self.vl_positions is not None:
                if vl.shape[1] > self.vl_positions.shape[1]:
                    raise ValueError(
                        f"{vl.shape[1]} VL tokens exceed GrootHeadConfig.max_seq_len={self.cfg.max_seq_len} "
                        "positions of vl_position_embedding"
                    )
                vl = vl + self.vl_positions[:, : vl.shape[1]]
        else:
            vl, vl_mask = self.null_token.expand(batch, -1, -1), None
        vl = self.vl_norm(vl)
        for block in self.vl_adapter:
            vl = block(vl, vl_mask)
        kv = [block.attn.project_kv(vl) if block.cross else None for block in self.blocks]
        if rows is not None:  # back to one row per observation (the gradient sums over the repeats)
            kv = [None if pair is None else (pair[0][rows], pair[1][rows]) for pair in kv]
            vl_mask = None if vl_mask is None else vl_mask[rows]
        state_tok = self.state_encoder(
            F.pad(state, (0, self.cfg.max_state_dim - state.shape[-1]))[:, None], embodiment
        )
        return HeadContext(state_tok, kv, vl_mask, embodiment)

    def velocity(self, x_t: Tensor, t: Tensor, ctx: HeadContext) -> Tensor:
        """x_t [B, N, H, action_dim], t [B*N] -> predicted velocity [B, N, H, action_dim]."""
        batch, num_samples = x_t.shape[:2]
        buckets = timestep_buckets(t)
        emb = expand_samples(ctx.embodiment, num_samples)
        actions = F.pad(x_t.flatten(0, 1), (0, self.cfg.max_action_dim - self.action_dim))
        action_tok = self.action_encoder(actions, buckets, emb)
        action_tok = action_tok + self.position_embedding.weight[: self.horizon]
        future = self.future_tokens.expand(batch * num_samples, -1, -1)
        x = torch.cat([expand_samples(ctx.state, num_samples), future, action_tok], dim=1)
        temb = self.timestep_encoder(buckets)
        for block, kv in zip(self.blocks, ctx.kv):
            x = block(x, temb, kv, ctx.vl_mask, num_samples)
        shift, scale = self.proj_out_1(F.silu(temb)).chunk(2, dim=-1)
        x = self.norm_out(x) * (1 + scale[:, None]) + shift[:, None]
        out = self.action_decoder(self.proj_out_2(x[:, -self.horizon :]), emb)
        return out[..., : self.action_dim].view(batch, num_samples, self.horizon, self.action_dim)
