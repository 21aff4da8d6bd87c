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


def test_an_early_spike_gives_a_short_chunk_even_when_it_falls_back() -> None:
    """A crossing before min_chunk is raised to min_chunk, as AAC raises h_E; it is never skipped in
    favour of the whole chunk. Row 1 (no spike) shows the rows are independent."""
    motion = torch.ones(8, dtype=torch.float64)
    spike = torch.full((8,), 0.05, dtype=torch.float64)
    spike[1] = 0.5  # 10x the spread at step 1 only: u rises 3 ln 10 = 6.9 nats there, then falls back
    x = torch.cat([chunks(motion, spike), chunks(motion, torch.full((8,), 0.05, dtype=torch.float64))])
    sizes, u = relative_chunk_size(x, tau=1.0, min_chunk=3, eps=1e-12, eps_motion=1e-9)
    assert float(u[0, 1] - u[0, 0]) == pytest.approx(3 * math.log(10), abs=1e-6)
    assert sizes.tolist() == [3, 8]
    sizes, _ = relative_chunk_size(x, tau=1.0, min_chunk=1, eps=1e-12, eps_motion=1e-9)
    assert sizes.tolist() == [1, 8]  # execute step 0 only: step 1 is the first uncertain one


def test_the_medoid_is_the_consensus_sample() -> None:
    x = torch.zeros(1, 5, 4, 7)
    x[0, :, :, 0] = torch.tensor([0.0, 1.0, 1.1, 0.9, 5.0])[:, None]
    assert medoid_index(x).tolist() == [1]
    assert medoid_index(torch.zeros(2, 3, 4, 7)).tolist() == [0, 0]  # ties: the lowest index


def test_the_medoid_counts_only_the_steps_that_will_run() -> None:
    """Row 0: samples 0-2 agree on the first two steps but sample 0 has a wild tail; over 2 steps the tie
    goes to the lowest index (0), over all 4 steps to sample 2. Row 1 keeps its own answer."""
    x = torch.zeros(2, 3, 4, 7)
    x[0, 0, 2:, 0] = 10.0  # sample 0's tail diverges
    x[0, 2, 2:, 0] = 1.0
    x[1, :, :, 1] = torch.tensor([3.0, 0.0, 1.0])[:, None]  # sample 2 sits between the others
    assert medoid_index(x).tolist() == [2, 2]
    assert medoid_index(x, torch.tensor([2, 4])).tolist() == [0, 2]
    with pytest.raises(ValueError, match="lengths"):
        medoid_index(x, torch.tensor([0, 4]))
    with pytest.raises(ValueError, match="lengths"):
        medoid_index(x, torch.tensor([5, 4]))


def test_bad_inputs_name_the_argument() -> None:
    with pytest.raises(ValueError, match="chunks"):
        relative_uncertainty(torch.zeros(2, 3, 4))
    with pytest.raises(ValueError, match="N >= 2"):
        relative_uncertainty(torch.zeros(1, 1, 4, 7))
    with pytest.raises(ValueError, match="H >= 2"):
        relative_uncertainty(torch.zeros(1, 3, 1, 7))
    with pytest.raises(ValueError, match="min_chunk"):
        relative_chunk_size(torch.zeros(1, 3, 4, 7), min_chunk=5)
