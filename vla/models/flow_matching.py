"""Flow matching exactly as GR00T N1.5: t = 1 is the clean action, t = 0 pure noise.

Training draws s ~ Beta(1.5, 1) and uses t = (0.999 - s) / 0.999, which puts more mass near
t = 1 (fine detail) than a uniform draw; inference integrates K Euler steps from t = 0.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

NUM_TIMESTEP_BUCKETS = 1000  # GR00T discretizes t into integer buckets for its timestep embedding


def sample_flow_time(
    batch_size: int,
    *,
    alpha: float = 1.5,
    beta: float = 1.0,
    noise_s: float = 0.999,
    device: torch.device | str = "cpu",
    generator: torch.Generator | None = None,
) -> Tensor:
    """GR00T's training-time distribution of t, shape [batch_size]."""
    # torch's Beta takes no generator; Beta(a, b) = X / (X + Y) with X ~ Gamma(a), Y ~ Gamma(b) does.
    if generator is None:
        s = torch.distributions.Beta(alpha, beta).sample((batch_size,)).to(device)
    else:
        x = torch._standard_gamma(torch.full((batch_size,), alpha, device=device), generator=generator)
        y = torch._standard_gamma(torch.full((batch_size,), beta, device=device), generator=generator)
        s = x / (x + y)
    return (noise_s - s) / noise_s


def interpolate(actions: Tensor, noise: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
    """Return (x_t, target velocity) for actions and noise [B, H, D] and t [B]."""
    t_ = t.view(-1, *([1] * (actions.dim() - 1)))
    x_t = (1 - t_) * noise + t_ * actions
    return x_t, actions - noise


def timestep_buckets(t: Tensor) -> Tensor:
    """Integer buckets 0..999 of t, as GR00T feeds its sinusoidal timestep embedding."""
    return (t * NUM_TIMESTEP_BUCKETS).long().clamp_(0, NUM_TIMESTEP_BUCKETS - 1)


def euler_integrate(velocity: Callable[[Tensor, Tensor], Tensor], noise: Tensor, num_steps: int) -> Tensor:
    """K Euler steps at t = 0, 1/K, ..., (K-1)/K from `noise` [..., H, D] to action chunks.

    `velocity(x, t)` gets t flattened over the leading dims (shape [prod(noise.shape[:-2])])."""
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    x = noise
    dt = 1.0 / num_steps
    for k in range(num_steps):
        t = torch.full((x.shape[:-2].numel(),), k * dt, device=x.device, dtype=x.dtype)
        x = x + dt * velocity(x, t)
    return x
