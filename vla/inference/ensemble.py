"""ACT temporal ensembling with per-env reset, and the EMA blend baseline of BID.

Contract: docs/strategies.md, "ACT temporal ensembling" and "EMA blend". Both work on raw actions.
"""

from __future__ import annotations

import torch
from torch import Tensor

from vla.inference._validate import check_finite_number, check_float_tensor, check_int, shape_str


class TemporalEnsembler:
    """ACT's temporal ensembling (Algorithm 2 of the ACT paper), queried every env step.

    The action at step t is sum_i w_i a_t^(s_i) / sum_i w_i over the chunks issued at s_i <= t with
    t - s_i < H, oldest first, w_i = exp(-coeff * i). Per env and per future step it keeps the weighted sum
    of the predictions so far and their count, which is LeRobot's `ACTTemporalEnsembler` online update
    rewritten as a sum (identical for lockstep envs without reset, up to rounding) but with a per-env count,
    so `reset(env_mask)` can restart some envs' episodes while the others keep their history.
    """

    def __init__(self, chunk_size: int, coeff: float = 0.01) -> None:
        self.chunk_size = check_int(chunk_size, "chunk_size", 1)
        self.coeff = check_finite_number(coeff, "coeff")
        self._weights = torch.exp(-self.coeff * torch.arange(self.chunk_size, dtype=torch.float64))
        self._weights_cumsum = torch.cumsum(self._weights, dim=0)
        self._sum: Tensor | None = None  # [B, H - 1, D] float64, weighted sum for steps t+1 .. t+H-1
        self._count: Tensor | None = None  # [B, H - 1] long, how many chunks contributed to each

    def reset(self, env_mask: Tensor | None = None) -> None:
        """Forget the history of the envs in `env_mask` (BoolTensor [B]); None forgets all (and the batch size)."""
        if env_mask is None:
            self._sum = self._count = None
            return
        if not isinstance(env_mask, Tensor) or env_mask.dtype != torch.bool or env_mask.ndim != 1:
            shape = shape_str(env_mask) if isinstance(env_mask, Tensor) else type(env_mask).__name__
            raise ValueError(f"env_mask must be a 1-D BoolTensor [B], got {shape}")
        if self._sum is None or self._count is None:
            return  # nothing recorded yet: every env starts fresh anyway
        if env_mask.shape[0] != self._count.shape[0]:
            raise ValueError(
                f"env_mask must have shape [B] = ({self._count.shape[0]},) like the chunks so far, "
                f"got shape {shape_str(env_mask)}"
            )
        keep = ~env_mask.to(self._count.device)
        self._sum = self._sum * keep[:, None, None]
        self._count = self._count * keep[:, None]

    def update(self, chunk: Tensor) -> Tensor:
        """Add the chunk predicted at this step ([B, H, D] raw actions) and return the action to execute [B, D]."""
        check_float_tensor(chunk, "chunk", "[B, H, D]", 3)
        b, h, d = chunk.shape
        if h != self.chunk_size:
            raise ValueError(
                f"chunk must have H = chunk_size = {self.chunk_size}, got shape {shape_str(chunk)}"
            )
        if b < 1 or d < 1:
            raise ValueError(f"chunk must have B >= 1 and D >= 1, got shape {shape_str(chunk)}")
        x = chunk.detach().to(torch.float64)
        if self._sum is None or self._count is None:
            self._sum = x.new_zeros(b, h - 1, d)
            self._count = torch.zeros(b, h - 1, dtype=torch.long, device=x.device)
        elif self._sum.shape[0] != b or self._sum.shape[2] != d:
            raise ValueError(
                f"chunk must have shape [B, H, D] = ({self._sum.shape[0]}, {h}, {self._sum.shape[2]}) like the "
                f"chunks so far (reset() first to change B or D), got shape {shape_str(chunk)}"
            )
        if self._weights.device != x.device:
            self._weights = self._weights.to(x.device)
            self._weights_cumsum = self._weights_cumsum.to(x.device)
        if self._sum.device != x.device:
            self._sum, self._count = self._sum.to(x.device), self._count.to(x.device)

        # Step j of the new chunk is the (count_j)-th prediction of its time step (0-based, oldest first).
        count = torch.cat([self._count, self._count.new_zeros(b, 1)], dim=1)  # [B, H]
        total = torch.cat([self._sum, x.new_zeros(b, 1, d)], dim=1) + self._weights[count].unsqueeze(-1) * x
        action = total[:, 0] / self._weights_cumsum[count[:, 0]].unsqueeze(-1)
        self._sum, self._count = total[:, 1:], count[:, 1:] + 1
        return action.to(chunk.dtype)


def ema_blend(chunk: Tensor, prior: Tensor | None, beta: float = 0.5) -> Tensor:
    """out[:, :P] = beta * prior + (1 - beta) * chunk[:, :P], out[:, P:] = chunk[:, P:], P = min(P, H).

    `prior` is the previous chunk's unexecuted tail aligned to the current step; None returns the chunk
    unchanged. Result in chunk's dtype, on its device; the inputs are not modified.
    """
    check_float_tensor(chunk, "chunk", "[B, H, D]", 3)
    beta = check_finite_number(beta, "beta")
    if prior is None:
        return chunk
    check_float_tensor(prior, "prior", "[B, P, D]", 3)
    if prior.shape[0] != chunk.shape[0] or prior.shape[2] != chunk.shape[2]:
        raise ValueError(
            f"prior must have shape [B, P, D] with B, D of chunk {shape_str(chunk)}, got shape {shape_str(prior)}"
        )
    if prior.device != chunk.device:
        raise ValueError(f"prior is on {prior.device} but chunk is on {chunk.device}")
    p = min(prior.shape[1], chunk.shape[1])
    head = beta * prior[:, :p].to(chunk.dtype) + (1.0 - beta) * chunk[:, :p]
    return torch.cat([head, chunk[:, p:]], dim=1)
