"""BID: bidirectional decoding (Liu et al., ICLR 2025), the pure selection kernel.

Contract: docs/strategies.md, "BID". Among N strong samples, keep the K most coherent with the previously
executed chunk (backward coherence), then pick the survivor closest to its strong neighbours (consensus)
and farthest from the weak policy's samples (contrast). Vectorized over B; float64 internally so that
near-equal scores are not turned into false ties by rounding.

Reference: `YuejiangLIU/bid_diffusion`, `diffusion_policy/sampler/multi.py::bidirectional_sampler`. With
`weak=None` this returns that function's choice; with a weak policy it follows the contract's definition
(Neg indexed by the strong sample), where the reference indexes it by the weak sample.
"""

from __future__ import annotations

import torch
from torch import Tensor

from vla.inference._validate import (
    check_finite_number,
    check_float_tensor,
    check_int,
    check_same_device,
    shape_str,
)


def _validate(strong: Tensor, weak: Tensor | None, prior: Tensor | None, beta: float, num_mode: int) -> None:
    check_float_tensor(strong, "strong", "[B, N, H, D]", 4)
    _, n, h, d = strong.shape
    if n < 1:
        raise ValueError(f"strong must have N >= 1 samples, got shape {shape_str(strong)}")
    if h < 1 or d < 1:
        raise ValueError(f"strong must have H >= 1 and D >= 1, got shape {shape_str(strong)}")
    if weak is not None:
        check_float_tensor(weak, "weak", "[B, N, H, D]", 4)
        if weak.shape != strong.shape:
            raise ValueError(
                f"weak must have the shape of strong {shape_str(strong)}, got shape {shape_str(weak)}"
            )
        check_same_device(weak, "weak", strong, "strong")
    if prior is not None:
        check_float_tensor(prior, "prior", "[B, P, D]", 3)
        p = prior.shape[1]
        if prior.shape[0] != strong.shape[0] or prior.shape[2] != d or not 1 <= p <= h:
            raise ValueError(
                f"prior must have shape [B, P, D] with B, D of strong {shape_str(strong)} and 1 <= P <= H, "
                f"got shape {shape_str(prior)}"
            )
        check_same_device(prior, "prior", strong, "strong")
    if check_finite_number(beta, "beta") < 0:
        raise ValueError(f"beta must be >= 0 (a decay factor), got {beta!r}")
    check_int(num_mode, "num_mode", 1)


def _coherence(samples: Tensor, prior: Tensor, weights: Tensor) -> Tensor:
    """L_B [B, N]: beta-weighted mean over tau < P of ||a_tau - prior_tau||_2."""
    p = prior.shape[1]
    dist = torch.linalg.vector_norm(samples[:, :, :p] - prior.unsqueeze(1), dim=-1)  # [B, N, P]
    return (dist * weights).sum(dim=-1)  # summed as the reference does, for the same rounding in the sort


def _survivors(samples: Tensor, cost: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The k samples of smallest cost (ties: lower index first, hence a stable sort) and their indices."""
    index = torch.sort(cost, dim=1, stable=True).indices[:, :k]  # [B, K]
    picked = samples.gather(1, index[:, :, None, None].expand(-1, -1, *samples.shape[2:]))
    return picked, index


def _pairwise(a: Tensor, b: Tensor) -> Tensor:
    """dist(a_i, b_j) [B, Ka, Kb]: mean over tau of the per-step Euclidean distance.

    cdist per (batch, step) without the matmul expansion: differences are taken directly, so identical
    chunks are at distance exactly 0 (exact ties stay ties), at about half the cost of broadcasting.
    """
    per_step = torch.cdist(a.transpose(1, 2), b.transpose(1, 2), compute_mode="donot_use_mm_for_euclid_dist")
    return per_step.mean(dim=1)  # [B, H, Ka, Kb] -> [B, Ka, Kb]


def _mean_smallest(dist: Tensor, k: int) -> Tensor:
    """Mean of the k smallest entries of each row of [B, K, M] -> [B, K], summed in ascending order as the
    reference does (its sorted top-k), so equal distances give bit-equal scores."""
    return torch.topk(dist, k, dim=-1, largest=False, sorted=True).values.mean(dim=-1)


@torch.no_grad()
def bid_select(
    strong: Tensor,
    weak: Tensor | None,
    prior: Tensor | None,
    *,
    beta: float = 0.5,
    num_mode: int = 3,
) -> Tensor:
    """Index in [0, N) of the selected strong sample per batch row, LongTensor [B] on strong's device.

    strong/weak: [B, N, H, D] raw action samples (weak may be None: no forward contrast); prior: [B, P, D]
    the previous chunk's unexecuted tail aligned to the current step, for the whole batch (or None).
    """
    _validate(strong, weak, prior, beta, num_mode)
    b, n, _, _ = strong.shape
    s = strong.to(torch.float64)
    w = None if weak is None else weak.to(torch.float64)

    if prior is None:
        k = n
        index = torch.arange(n, device=s.device).expand(b, n)
        score = s.new_zeros(b, n)
    else:
        pr = prior.to(torch.float64)
        decay = beta ** torch.arange(pr.shape[1], dtype=torch.float64, device=s.device)
        decay = decay / decay.sum()
        k = max(1, n // num_mode)
        cost = _coherence(s, pr, decay)
        s, index = _survivors(s, cost, k)
        score = cost.gather(1, index)  # L_B of the survivors, in survivor order (by L_B, then index)
        if w is not None:
            w, _ = _survivors(w, _coherence(w, pr, decay), k)

    half = k // 2
    if half > 0:
        # Pos: the `half` nearest *other* strong survivors (self excluded by an infinite self-distance).
        pos = _pairwise(s, s)
        pos.diagonal(dim1=1, dim2=2).fill_(float("inf"))
        score = score + _mean_smallest(pos, half)
        if w is not None:
            score = score - _mean_smallest(_pairwise(s, w), half)  # Neg, indexed by the strong sample
    # First minimum = lower survivor position: the lower index in N without a prior, else the lower L_B (then
    # the lower index), which is the reference's order; exact ties of different L_B are measure-zero anyway.
    choice = torch.argmin(score, dim=1, keepdim=True)
    return index.gather(1, choice).squeeze(1)
