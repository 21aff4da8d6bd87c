"""AAC: adaptive action chunking, the pure tensor kernel (contract: docs/strategies.md, "AAC").

Per batch row, the chunk size h* = max(xi, h_E): h_E is the step before the largest jump in the running
mean of the per-step action entropy over N sampled chunks (execute while the samples still agree), and
xi is a motion lower bound on sample 0 (never replan before the arm has moved alpha controller units),
as in the authors' `action_entropy_v2.py::select_chunk_size`.

Everything is vectorized over B and N; the only loop is a log2(H)-step prefix scan for the quaternion
composition. Internals are float64: in float32 `1 - 1e-9 == 1` (NaN gripper entropy) and rounding turns
exact entropy ties into noise that moves the argmax.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import torch
from torch import Tensor

from vla.inference._validate import (
    check_finite_number,
    check_float_tensor,
    check_int,
    check_same_device,
    shape_str,
)

_LOG_2PI_E = math.log(2.0 * math.pi * math.e)
_P_CLIP = 1e-9


class AACDiagnostics(NamedTuple):
    """What the rule saw, for plots and logs (float64 unless noted; all on the input's device)."""

    entropy: Tensor  # [B, H] E(t) = E_pos + E_rot + E_grip
    entropy_pos: Tensor  # [B, H] Gaussian entropy of the translation deltas
    entropy_rot: Tensor  # [B, H] Gaussian entropy of the axis-angle deltas
    entropy_grip: Tensor  # [B, H] Bernoulli entropy of the binarized gripper
    mean_entropy: Tensor  # [B, H] Ebar_h = mean(E(0..h-1)), column h-1 holds h = 1..H
    h_entropy: Tensor  # [B] long, h_E after the min_chunk floor
    motion: Tensor  # [B, H] m(k) on sample 0, column k-1 holds k = 1..H (k < min_chunk is ignored)
    xi: Tensor  # [B] long, first k >= min_chunk with m(k) > alpha, else H
    chunk_size: Tensor  # [B] long, h* = max(xi, h_E)


def _validate(
    chunks: Tensor, raw: Tensor | None, alpha: float, gripper_weight: float, min_chunk: int, eps: float
) -> Tensor:
    check_float_tensor(chunks, "chunks", "[B, N, H, 7]", 4)
    _, n, h, d = chunks.shape
    if d != 7:
        raise ValueError(
            f"chunks must have D = 7 ([dx, dy, dz, rx, ry, rz, g]), got shape {shape_str(chunks)}"
        )
    if n < 1:
        raise ValueError(f"chunks must have N >= 1 samples, got shape {shape_str(chunks)}")
    if h < 2:
        raise ValueError(f"chunks must have horizon H >= 2, got shape {shape_str(chunks)}")
    if raw is None:
        raw = chunks
    else:
        check_float_tensor(raw, "raw", "[B, N, H, 7]", 4)
        if raw.shape != chunks.shape:
            raise ValueError(
                f"raw must have the shape of chunks {shape_str(chunks)}, got shape {shape_str(raw)}"
            )
        check_same_device(raw, "raw", chunks, "chunks")
    check_finite_number(alpha, "alpha")
    check_finite_number(gripper_weight, "gripper_weight")
    check_int(min_chunk, "min_chunk", 1)
    if min_chunk > h:
        raise ValueError(
            f"min_chunk must be <= H, got min_chunk={min_chunk} for chunks of shape {shape_str(chunks)}"
        )
    if check_finite_number(eps, "eps") <= 0:
        raise ValueError(f"eps must be > 0 (it keeps the log-determinant finite), got {eps!r}")
    return raw


def _gaussian_entropies(xs: Tensor, eps: float) -> tuple[Tensor, Tensor]:
    """E_pos, E_rot [B, H] from xs [N, 6, B, H] (float64): two separate 3x3 Gaussians, unbiased covariance.

    Samples lead the layout so that every reduction runs over the outermost axis of contiguous [B, H] planes
    (much faster on CPU than batched 3x3 matmuls); the log-determinant is a closed-form 3x3 Cholesky, as
    in the authors' code, batched over (group, B, H).
    """
    n, _, b, h = xs.shape
    if n == 1:
        zero = xs.new_zeros(b, h)
        return zero, zero.clone()
    y = xs - xs.mean(dim=0)
    cov = (y.view(n, 2, 3, 1, b, h) * y.view(n, 2, 1, 3, b, h)).sum(dim=0).div_(n - 1)  # [2, 3, 3, B, H]
    a11, a22, a33 = (cov.diagonal(dim1=1, dim2=2) + eps).unbind(-1)
    a21, a31, a32 = cov[:, 1, 0], cov[:, 2, 0], cov[:, 2, 1]
    # Cholesky pivots of cov + eps*I (positive definite, so all three are > 0): det = a11 * d2 * d3.
    t21, t31 = a21 / a11, a31 / a11
    d2 = torch.addcmul(a22, t21, a21, value=-1.0)
    m = torch.addcmul(a32, t31, a21, value=-1.0)
    d3 = torch.addcmul(torch.addcmul(a33, t31, a31, value=-1.0), m, m / d2, value=-1.0)
    ent = torch.log(a11 * d2 * d3).mul_(0.5).add_(1.5 * _LOG_2PI_E)  # [2, B, H]
    return ent[0], ent[1]


def _bernoulli_entropy(g: Tensor) -> Tensor:
    """E_grip [B, H] from the raw gripper values g [B, N, H]: p = fraction of samples with g > 0.

    Evaluated literally in float64, as the authors do: the clip bounds are not symmetric in float64
    (1 - (1 - 1e-9) != 1e-9), so an all-open step has a ~5.6e-16 higher entropy than an all-closed one.
    When the Gaussian terms are exactly flat (N = 1) that is what moves the authors' h_E, so it is kept.
    """
    p = ((g > 0).sum(dim=1).to(torch.float64) / g.shape[1]).clamp_(_P_CLIP, 1.0 - _P_CLIP)
    return torch.special.entr(p) + torch.special.entr(1.0 - p)  # -(p log p + (1 - p) log(1 - p))


# Hamilton product as a bilinear map on (w, x, y, z): (a * b)_k = sum_ij a_i b_j T[i, j, k].
_QUAT_TERMS = (
    (0, 0, 0, 1.0), (1, 1, 0, -1.0), (2, 2, 0, -1.0), (3, 3, 0, -1.0),
    (0, 1, 1, 1.0), (1, 0, 1, 1.0), (2, 3, 1, 1.0), (3, 2, 1, -1.0),
    (0, 2, 2, 1.0), (1, 3, 2, -1.0), (2, 0, 2, 1.0), (3, 1, 2, 1.0),
    (0, 3, 3, 1.0), (1, 2, 3, 1.0), (2, 1, 3, -1.0), (3, 0, 3, 1.0),
)  # fmt: skip


class _Constants(NamedTuple):
    steps: Tensor  # [H] 1..H
    jump_denominators: Tensor  # [H - 1] h * (h + 1) for h = 1..H-1
    quat_product: Tensor  # [16, 4] T, so a batch of products is one outer product and one matmul
    identity: Tensor  # [4] the identity quaternion


@functools.lru_cache(maxsize=16)
def _constants(h: int, device: torch.device) -> _Constants:
    """Small per-(H, device) tensors, built once: each op saved is a few microseconds per replan."""
    t = torch.zeros(4, 4, 4, dtype=torch.float64)
    for i, j, k, sign in _QUAT_TERMS:
        t[i, j, k] = sign
    steps = torch.arange(1, h + 1, dtype=torch.float64)
    return _Constants(
        steps=steps.to(device),
        jump_denominators=(steps[:-1] * steps[1:]).to(device),
        quat_product=t.reshape(16, 4).to(device),
        identity=torch.tensor([1.0, 0.0, 0.0, 0.0], dtype=torch.float64, device=device),
    )


def _composed_angles(rotvec: Tensor, consts: _Constants) -> Tensor:
    """angle(q_{k-1} * ... * q_0) for k = 1..H from axis-angle deltas [B, H, 3] (float64) -> [B, H].

    A Hillis-Steele prefix scan (log2(H) batched products, not H sequential ones); the product is
    associative, so this is the same left-multiplied composition up to float64 rounding.
    """
    b, h, _ = rotvec.shape
    theta = torch.linalg.vector_norm(rotvec, dim=-1, keepdim=True)
    # sin(theta/2)/theta = sinc(theta / 2pi) / 2, exact (the identity quaternion) at theta = 0.
    quats = torch.cat([torch.cos(0.5 * theta), rotvec * (0.5 * torch.sinc(theta * (0.5 / math.pi)))], dim=-1)
    # H identity quaternions in front of q_0..q_{H-1}, so the shifted operand is a plain slice.
    pad = consts.identity.expand(b, h, 4)
    buf = torch.cat([pad, quats], dim=1)
    step = 1
    while step < h:
        # buf[h + k] = q_k * ... * q_{k-step+1}; times the next older block buf[h + k - step] on the right.
        newer, older = buf[:, h:], buf[:, h - step : 2 * h - step]
        prod = (newer.unsqueeze(-1) * older.unsqueeze(-2)).view(b, h, 16) @ consts.quat_product
        buf = torch.cat([pad, prod], dim=1)
        step *= 2
    return 2.0 * torch.acos(buf[:, h:, 0].clamp(-1.0, 1.0))  # no sign canonicalization: in [0, 2*pi]


@torch.no_grad()
def aac_diagnostics(
    chunks: Tensor,
    raw: Tensor | None = None,
    *,
    alpha: float = 3.0,
    gripper_weight: float = 0.2,
    min_chunk: int = 2,
    eps: float = 1e-6,
) -> AACDiagnostics:
    """The full AAC computation; `select_chunk_size` returns its `chunk_size` (one implementation).

    chunks: [B, N, H, 7] normalized samples (entropy of pos/rot); raw: the same samples in the env's action
    space (gripper entropy and the motion bound), defaulting to `chunks`.
    """
    raw = _validate(chunks, raw, alpha, gripper_weight, min_chunk, eps)
    alpha, gripper_weight, eps, min_chunk = float(alpha), float(gripper_weight), float(eps), int(min_chunk)
    b, n, h, _ = chunks.shape
    consts = _constants(h, chunks.device)

    # 1. Per-step entropy over the N samples: [N, 6, B, H] float64 in one copy (see _gaussian_entropies).
    xs = torch.empty((n, 6, b, h), dtype=torch.float64, device=chunks.device)
    xs.copy_(chunks[..., :6].permute(1, 3, 0, 2))
    e_pos, e_rot = _gaussian_entropies(xs, eps)
    e_grip = _bernoulli_entropy(raw[..., 6])  # only the sign is used: no cast needed
    entropy = e_pos + e_rot + e_grip

    # 2-3. Running mean and its largest jump Ebar_{h+1} - Ebar_h = (h * d_h - S_h) / (h * (h + 1)), with
    # d_t = E(t) - E(0) and S_h = d_0 + ... + d_{h-1}. When E(t) takes few distinct values (identical samples,
    # N = 1) the offsets and their sums are exact, so jumps that are equal in exact arithmetic are equal
    # floats and the first-maximum rule is not decided by rounding (a flat curve gives h = 1).
    offsets = entropy - entropy[:, :1]
    sums = torch.cumsum(offsets, dim=1)  # S_1 .. S_H
    mean_entropy = entropy[:, :1] + sums / consts.steps
    jumps = torch.addcmul(-sums[:, :-1], consts.steps[:-1], offsets[:, 1:]) / consts.jump_denominators
    h_entropy = (jumps.argmax(dim=1) + 1).clamp_(min=min_chunk)  # argmax returns the first maximum

    # 4. Motion lower bound on sample 0: m(k) for k = 1..H in column k - 1.
    r0 = raw[:, 0].to(torch.float64)  # [B, H, 7]
    translation = torch.linalg.vector_norm(torch.cumsum(r0[..., :3], dim=1), dim=-1)
    rotation = _composed_angles(r0[..., 3:6], consts)
    grip = r0[..., 6] > 0
    # The binarized gripper changes between consecutive steps i < k iff some step before k differs from step 0.
    toggled = torch.cumsum(grip != grip[:, :1], dim=1) > 0
    motion = torch.add(translation + rotation, toggled, alpha=gripper_weight)
    exceed = motion[:, min_chunk - 1 :] > alpha  # k = min_chunk..H
    exceed[:, -1] = True  # no k exceeds before H: xi = H either way
    xi = exceed.max(dim=1).indices + min_chunk  # the first True

    # 5. Never shorter than the motion bound or the entropy elbow.
    chunk_size = torch.maximum(xi, h_entropy)
    return AACDiagnostics(
        entropy=entropy,
        entropy_pos=e_pos,
        entropy_rot=e_rot,
        entropy_grip=e_grip,
        mean_entropy=mean_entropy,
        h_entropy=h_entropy,
        motion=motion,
        xi=xi,
        chunk_size=chunk_size,
    )


def select_chunk_size(
    chunks: Tensor,
    raw: Tensor | None = None,
    *,
    alpha: float = 3.0,
    gripper_weight: float = 0.2,
    min_chunk: int = 2,
    eps: float = 1e-6,
) -> Tensor:
    """AAC chunk size h* per batch row, LongTensor [B] in [min_chunk, H] (see `aac_diagnostics`)."""
    return aac_diagnostics(
        chunks, raw, alpha=alpha, gripper_weight=gripper_weight, min_chunk=min_chunk, eps=eps
    ).chunk_size


@torch.no_grad()
def calibrate_alpha(raw_chunks: Tensor, quantile: float = 0.9, gripper_weight: float = 0.2) -> float:
    """`alpha: auto`: the motion bound m(H) of the training demonstrations' H-step action chunks, at
    `quantile`, so that xi only binds on the fastest chunks of the data (with robosuite's OSC inputs a
    fixed alpha = 3 made xi set h* almost everywhere, leaving the entropy rule idle).

    raw_chunks: [M, H, 7] demonstrated chunks in the env's action space."""
    if raw_chunks.dim() != 3 or raw_chunks.shape[-1] != 7 or raw_chunks.shape[1] < 2:
        raise ValueError(f"raw_chunks must be [M, H>=2, 7], got shape {tuple(raw_chunks.shape)}")
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be in (0, 1), got {quantile}")
    chunks = raw_chunks[:, None]  # each demo chunk as a single sample
    motion = aac_diagnostics(chunks, chunks, alpha=1e9, gripper_weight=gripper_weight).motion[:, -1]
    return float(torch.quantile(motion.double(), quantile))
