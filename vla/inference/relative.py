"""Relative-uncertainty chunking: how far ahead N sampled chunks still agree, measured against the motion
they plan, so that an arm slowing near its target does not read as growing confidence.

docs/entropy/README.md found that AAC's absolute translation entropy falls along the chunk as the arm
decelerates, while the samples' spread *relative to the planned motion* rises. This kernel thresholds
the relative one:

    u(t) = 0.5 logdet(Cov_n[dx_t] + eps I) - 3 log(|mean_n dx_t| + eps_motion)      (raw units, nats)

the Gaussian translation entropy less that of a spread proportional to the motion (constants dropped).
The chunk size is the first k >= 1 with u(k) - u(0) > tau (execute steps 0..k-1), else H, raised to
min_chunk as AAC raises its h_E: an early crossing gives a short chunk even if u falls back later.
`medoid_index` picks the sample closest to all others over the steps that will run, a consensus to
execute instead of sample 0. eps_motion bounds the motion term where the arm stops: with the experts'
0.5-1.0 units per step, a stop still raises u by several nats unless the samples agree on it.
Pure torch, float64 inside, no loop over samples.
"""

from __future__ import annotations

import torch
from torch import Tensor

from vla.inference._validate import check_finite_number, check_float_tensor, check_int, shape_str


def _check(chunks: Tensor, name: str = "chunks") -> None:
    check_float_tensor(chunks, name, "[B, N, H, D]", 4)
    _, n, h, d = chunks.shape
    if n < 2 or h < 2 or d < 3:
        raise ValueError(
            f"{name} must have N >= 2 (one sample has no spread), H >= 2 and D >= 3, "
            f"got shape {shape_str(chunks)}"
        )


def relative_uncertainty(chunks: Tensor, *, eps: float = 1e-6, eps_motion: float = 1e-2) -> Tensor:
    """u(t) [B, H] of raw chunks [B, N, H, D] (translation = the first 3 dims)."""
    _check(chunks)
    check_finite_number(eps, "eps")
    check_finite_number(eps_motion, "eps_motion")
    if eps <= 0 or eps_motion <= 0:
        raise ValueError(f"eps and eps_motion must be > 0, got {eps} and {eps_motion}")
    x = chunks[..., :3].to(torch.float64)  # [B, N, H, 3]
    mean = x.mean(1)  # [B, H, 3]
    centred = x - mean[:, None]
    n = x.shape[1]
    cov = torch.einsum("bnhi,bnhj->bhij", centred, centred) / max(n - 1, 1)
    cov = cov + eps * torch.eye(3, dtype=torch.float64, device=x.device)
    spread = 0.5 * torch.logdet(cov)
    return spread - 3.0 * torch.log(mean.norm(dim=-1) + eps_motion)


def relative_chunk_size(
    chunks: Tensor,
    *,
    tau: float = 1.0,
    min_chunk: int = 2,
    eps: float = 1e-6,
    eps_motion: float = 1e-2,
) -> tuple[Tensor, Tensor]:
    """(chunk sizes LongTensor [B], u [B, H]): the first k >= 1 with u(k) - u(0) > tau, else H; at least
    min_chunk."""
    u = relative_uncertainty(chunks, eps=eps, eps_motion=eps_motion)
    h = u.shape[1]
    check_finite_number(tau, "tau")
    check_int(min_chunk, "min_chunk", 1)
    if min_chunk > h:
        raise ValueError(
            f"min_chunk must be <= H, got min_chunk={min_chunk} for chunks of shape {shape_str(chunks)}"
        )
    rise = u - u[:, :1]
    steps = torch.arange(h, device=u.device)
    crossed = (rise > tau) & (steps >= 1)  # step k crossed: execute 0..k-1
    first = torch.where(crossed, steps, torch.full_like(steps, h)).min(1).values
    return first.clamp(min=min_chunk).long(), u


def medoid_index(chunks: Tensor, lengths: Tensor | None = None) -> Tensor:
    """LongTensor [B]: per row, the sample whose summed L2 distance to the others is least, over the first
    lengths[b] steps (default: all H), since only those run; ties to the lowest index."""
    check_float_tensor(chunks, "chunks", "[B, N, H, D]", 4)
    b, n, h, _ = chunks.shape
    if n < 1:
        raise ValueError(f"chunks must have N >= 1, got shape {shape_str(chunks)}")
    x = chunks.to(torch.float64)
    if lengths is not None:
        lengths = torch.as_tensor(lengths, device=chunks.device)
        if lengths.shape != (b,) or bool(((lengths < 1) | (lengths > h)).any()):
            raise ValueError(
                f"lengths must be [B] = [{b}] integers in [1, {h}], got {lengths.tolist()} "
                f"for chunks of shape {shape_str(chunks)}"
            )
        keep = torch.arange(h, device=chunks.device)[None, :] < lengths[:, None]  # [B, H]
        x = x * keep[:, None, :, None]
    flat = x.flatten(2)
    distances = torch.cdist(flat, flat).sum(-1)  # [B, N]
    return distances.argmin(1)
