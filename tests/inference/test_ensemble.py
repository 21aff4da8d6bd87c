"""Temporal ensembling against the offline formula and LeRobot's online update; the EMA blend formula."""

from __future__ import annotations

import math

import pytest
import torch

from tests.helpers import RunIf
from vla.inference.ensemble import TemporalEnsembler, ema_blend


def _chunks(steps: int, batch: int = 3, horizon: int = 5, dim: int = 4, seed: int = 0) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return [torch.randn(batch, horizon, dim, generator=gen, dtype=torch.float64) for _ in range(steps)]


def offline(chunks: list[torch.Tensor], t: int, coeff: float, start: int = 0) -> torch.Tensor:
    """sum_i w_i a_t^(s_i) / sum_i w_i over chunks issued at start <= s_i <= t, t - s_i < H, oldest first."""
    horizon = chunks[0].shape[1]
    issued = [s for s in range(start, t + 1) if t - s < horizon]
    weights = [math.exp(-coeff * i) for i in range(len(issued))]
    total = sum(w * chunks[s][:, t - s] for w, s in zip(weights, issued))
    return total / sum(weights)


class LeRobotOnline:
    """LeRobot's ACTTemporalEnsembler update (running weighted average + shared count), written from its
    source: on each call, rescale the running averages by the cumsum of weights so far, add the new
    prediction with the next weight, renormalize, append the new chunk's last step, pop the first."""

    def __init__(self, coeff: float, chunk_size: int) -> None:
        self.weights = torch.exp(-coeff * torch.arange(chunk_size))
        self.cumsum = torch.cumsum(self.weights, dim=0)
        self.avg: torch.Tensor | None = None
        self.count: torch.Tensor | None = None

    def update(self, actions: torch.Tensor) -> torch.Tensor:
        if self.avg is None:
            self.avg = actions.clone()
            self.count = torch.ones(actions.shape[1], 1, dtype=torch.long)
        else:
            self.avg = self.avg * self.cumsum[self.count - 1]
            self.avg = self.avg + actions[:, :-1] * self.weights[self.count]
            self.avg = self.avg / self.cumsum[self.count]
            self.count = torch.clamp(self.count + 1, max=actions.shape[1])
            self.avg = torch.cat([self.avg, actions[:, -1:]], dim=1)
            self.count = torch.cat([self.count, torch.ones_like(self.count[-1:])])
        action, self.avg, self.count = self.avg[:, 0], self.avg[:, 1:], self.count[1:]
        return action


@pytest.mark.parametrize("coeff", [0.01, 0.0, -0.3, 0.7])
def test_matches_offline_formula(coeff: float) -> None:
    chunks = _chunks(12)
    ens = TemporalEnsembler(chunk_size=5, coeff=coeff)
    for t, chunk in enumerate(chunks):
        out = ens.update(chunk)
        assert out.shape == (3, 4) and out.dtype == torch.float64
        torch.testing.assert_close(out, offline(chunks, t, coeff), rtol=1e-12, atol=1e-12)


def test_first_output_is_the_first_action_and_coeff_zero_is_uniform() -> None:
    chunks = _chunks(8)
    ens = TemporalEnsembler(5, coeff=0.0)
    assert torch.equal(ens.update(chunks[0]), chunks[0][:, 0])
    for t in range(1, 8):
        expected = torch.stack([chunks[s][:, t - s] for s in range(max(0, t - 4), t + 1)]).mean(dim=0)
        torch.testing.assert_close(ens.update(chunks[t]), expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("coeff", [0.01, -0.2])
def test_matches_lerobot_online_update_in_float32(coeff: float) -> None:
    chunks = [c.float() for c in _chunks(30, batch=4, horizon=16, dim=7, seed=1)]
    ours, theirs = TemporalEnsembler(16, coeff), LeRobotOnline(coeff, 16)
    for chunk in chunks:
        kept = chunk.clone()
        out = ours.update(chunk)
        assert out.dtype == torch.float32 and torch.equal(chunk, kept)
        torch.testing.assert_close(out, theirs.update(chunk), rtol=1e-5, atol=1e-5)


def test_reset_mask_restarts_only_the_masked_envs() -> None:
    chunks = _chunks(14, batch=3)
    plain, masked = TemporalEnsembler(5), TemporalEnsembler(5)
    reset_at = 6
    for t, chunk in enumerate(chunks):
        if t == reset_at:
            masked.reset(torch.tensor([False, True, False]))
        a, b = plain.update(chunk), masked.update(chunk)
        assert torch.equal(a[[0, 2]], b[[0, 2]])  # untouched envs: bit-identical to the run without reset
        if t >= reset_at:  # env 1 is ensembled from its new episode's chunks only
            torch.testing.assert_close(
                b[1], offline(chunks, t, 0.01, start=reset_at)[1], rtol=1e-12, atol=1e-12
            )
            # Differs while chunks from before the reset still cover step t, agrees once they are gone.
            assert torch.allclose(a[1], b[1]) == (t >= reset_at + 4)
    plain.reset()
    fresh = _chunks(1, batch=2, seed=5)[0]  # reset(None) also forgets the batch size
    assert torch.equal(plain.update(fresh), fresh[:, 0])


def test_reset_before_any_update_and_chunk_size_one() -> None:
    ens = TemporalEnsembler(1)
    ens.reset(torch.tensor([True, False]))
    chunk = torch.randn(2, 1, 3)
    assert torch.equal(ens.update(chunk), chunk[:, 0])
    assert torch.equal(ens.update(chunk * 2), chunk[:, 0] * 2)


def test_ensembler_invalid_input() -> None:
    with pytest.raises(ValueError, match="chunk_size"):
        TemporalEnsembler(0)
    with pytest.raises(ValueError, match="coeff"):
        TemporalEnsembler(4, coeff=float("nan"))
    ens = TemporalEnsembler(4)
    with pytest.raises(ValueError, match=r"chunk.*\(4, 7\)"):
        ens.update(torch.zeros(4, 7))
    with pytest.raises(ValueError, match=r"chunk.*chunk_size = 4.*\(2, 5, 7\)"):
        ens.update(torch.zeros(2, 5, 7))
    bad = torch.zeros(2, 4, 7)
    bad[1, 2, 3] = float("inf")
    with pytest.raises(ValueError, match=r"chunk .*finite.*\(2, 4, 7\)"):
        ens.update(bad)
    ens.update(torch.zeros(2, 4, 7))
    with pytest.raises(ValueError, match=r"chunk.*\(3, 4, 7\)"):
        ens.update(torch.zeros(3, 4, 7))
    with pytest.raises(ValueError, match=r"env_mask.*\(3,\)"):
        ens.reset(torch.zeros(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="env_mask"):
        ens.reset(torch.zeros(2))


@pytest.mark.parametrize("prior_len", [0, 3, 6, 9])
def test_ema_blend_formula(prior_len: int) -> None:
    gen = torch.Generator().manual_seed(prior_len)
    chunk = torch.randn(2, 6, 4, generator=gen)
    prior = torch.randn(2, prior_len, 4, generator=gen)
    kept = (chunk.clone(), prior.clone())
    out = ema_blend(chunk, prior, beta=0.25)
    p = min(prior_len, 6)
    assert out.shape == chunk.shape
    torch.testing.assert_close(out[:, :p], 0.25 * prior[:, :p] + 0.75 * chunk[:, :p])
    assert torch.equal(out[:, p:], chunk[:, p:])
    assert torch.equal(chunk, kept[0]) and torch.equal(prior, kept[1])


def test_ema_blend_defaults_and_none() -> None:
    chunk, prior = torch.ones(1, 4, 2), torch.zeros(1, 2, 2)
    assert torch.equal(ema_blend(chunk, None), chunk)
    assert torch.equal(ema_blend(chunk, prior)[0, :, 0], torch.tensor([0.5, 0.5, 1.0, 1.0]))


@pytest.mark.parametrize(
    ("chunk", "prior", "match"),
    [
        (torch.zeros(4, 7), None, r"chunk.*\(4, 7\)"),
        (torch.zeros(2, 4, 7), torch.zeros(4, 7), r"prior.*\(4, 7\)"),
        (torch.zeros(2, 4, 7), torch.zeros(3, 4, 7), r"prior.*\(3, 4, 7\)"),
        (torch.zeros(2, 4, 7), torch.zeros(2, 4, 6), r"prior.*\(2, 4, 6\)"),
        (torch.zeros(2, 4, 7), torch.full((2, 4, 7), float("nan")), r"prior .*finite"),
    ],
)
def test_ema_blend_invalid_input(chunk: torch.Tensor, prior: torch.Tensor | None, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ema_blend(chunk, prior)


@RunIf(cuda=True)
def test_follows_the_input_device() -> None:
    chunks = _chunks(8)
    cpu, gpu = TemporalEnsembler(5), TemporalEnsembler(5)
    for t, chunk in enumerate(chunks):
        if t == 4:
            mask = torch.tensor([True, False, True])
            cpu.reset(mask)
            gpu.reset(mask.cuda())
        out = gpu.update(chunk.cuda())
        assert out.device.type == "cuda"
        torch.testing.assert_close(out.cpu(), cpu.update(chunk))
    prior = torch.randn(3, 2, 4)
    torch.testing.assert_close(ema_blend(chunks[0].cuda(), prior.cuda()).cpu(), ema_blend(chunks[0], prior))
