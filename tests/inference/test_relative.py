"""Relative-uncertainty chunking on hand-made inputs whose answer is known."""

from __future__ import annotations

import math

import pytest
import torch

from vla.inference.relative import medoid_index, relative_chunk_size, relative_uncertainty


def chunks(motion: torch.Tensor, spread: torch.Tensor) -> torch.Tensor:
    """[1, 6, H, 7]: translation = motion(t) along x plus +-a e_i offsets whose sample covariance is
    exactly spread(t)^2 I (six samples, a = sqrt(5/2))."""
    h = len(motion)
    x = torch.zeros(1, 6, h, 7, dtype=torch.float64)
    x[..., 0] = motion
    offsets = math.sqrt(2.5) * torch.cat([torch.eye(3), -torch.eye(3)]).to(torch.float64)[[0, 3, 1, 4, 2, 5]]
    x[..., :3] += offsets[None, :, None, :] * spread[None, None, :, None]
    return x


def test_a_spread_proportional_to_the_motion_is_flat() -> None:
    motion = torch.linspace(1.0, 0.25, 16, dtype=torch.float64)
    u = relative_uncertainty(chunks(motion, 0.05 * motion), eps=1e-12, eps_motion=1e-9)
    assert torch.allclose(u[0], u[0, 0].expand(16), atol=0.05)  # the absolute entropy falls 3 ln 4 nats
    sizes, _ = relative_chunk_size(chunks(motion, 0.05 * motion), tau=0.5, eps=1e-12, eps_motion=1e-9)
    assert sizes.tolist() == [16]  # never crosses: execute the whole chunk


def test_a_constant_spread_on_a_slowing_arm_crosses_where_expected() -> None:
    motion = torch.linspace(1.0, 0.25, 16, dtype=torch.float64)
    u = relative_uncertainty(chunks(motion, torch.full((16,), 0.05)), eps=1e-12, eps_motion=1e-9)
    expected = -3 * torch.log(motion) + 3 * math.log(0.05)
    torch.testing.assert_close(u[0], expected, atol=1e-6, rtol=0)
    rise = 3 * torch.log(motion[0] / motion)
    k = int(torch.nonzero(rise > 1.0)[0])  # the first step whose rise exceeds tau = 1 nat
    sizes, _ = relative_chunk_size(
        chunks(motion, torch.full((16,), 0.05)), tau=1.0, eps=1e-12, eps_motion=1e-9
    )
    assert sizes.tolist() == [k]
    sizes, _ = relative_chunk_size(
        chunks(motion, torch.full((16,), 0.05)), tau=1.0, min_chunk=12, eps=1e-12, eps_motion=1e-9
    )
    assert sizes.tolist() == [12]  # crossed earlier, floored by min_chunk


def test_the_medoid_is_the_consensus_sample() -> None:
    x = torch.zeros(1, 5, 4, 7)
    x[0, :, :, 0] = torch.tensor([0.0, 1.0, 1.1, 0.9, 5.0])[:, None]
    assert medoid_index(x).tolist() == [1]
    assert medoid_index(torch.zeros(2, 3, 4, 7)).tolist() == [0, 0]  # ties: the lowest index


def test_bad_inputs_name_the_argument() -> None:
    with pytest.raises(ValueError, match="chunks"):
        relative_uncertainty(torch.zeros(2, 3, 4))
    with pytest.raises(ValueError, match="H >= 2"):
        relative_uncertainty(torch.zeros(1, 3, 1, 7))
    with pytest.raises(ValueError, match="min_chunk"):
        relative_chunk_size(torch.zeros(1, 3, 4, 7), min_chunk=5)
