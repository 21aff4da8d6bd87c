"""Rollout strategies: queue semantics, delay, per-env state, records — with scripted fake policies."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vla.inference.strategies import (
    AdaptiveChunking,
    BidirectionalDecoding,
    EMABlend,
    FixedChunk,
    InpaintingRTC,
    TemporalEnsembling,
)
from vla.models.mlp_head import MLPHeadConfig
from vla.policy import ChunkSamples, FlowPolicy, PolicyConfig
from vla.types import DataSpec

H, D = 8, 7


class CountingPolicy:
    """Chunk entry i of the k-th call made for an env equals 100 * k + i: shows what gets executed."""

    horizon, action_dim = H, D

    def __init__(self) -> None:
        self.calls = 0

    def sample_chunks(self, obs, num_samples=1, *, seeds=None, noise=None, inpaint=None):
        batch = len(next(iter(obs.values())))
        base = 100.0 * self.calls + torch.arange(H, dtype=torch.float64)
        self.calls += 1
        raw = base.view(1, 1, H, 1).expand(batch, num_samples, H, D).clone()
        return ChunkSamples(raw.clone(), raw)


def run(strategy, policy, steps: int, num_envs: int = 1) -> list[float]:
    strategy.start(num_envs)
    for env in range(num_envs):
        strategy.reset_env(env, 0, 10 + env)
    obs = {"x": np.zeros((num_envs, 1))}
    return [
        float(strategy.act(policy, obs, list(range(num_envs)), [t] * num_envs)[0, 0]) for t in range(steps)
    ]


def test_fixed_chunk_and_delay_semantics() -> None:
    assert run(FixedChunk(h=4), CountingPolicy(), 9) == [0, 1, 2, 3, 100, 101, 102, 103, 200]
    # delay 2: replan when 2 actions are left; the new chunk's first 2 actions are dropped
    strategy = FixedChunk(h=4, delay=2)
    assert run(strategy, CountingPolicy(), 8) == [0, 1, 2, 3, 102, 103, 202, 203]
    assert [r.step for r in strategy.records] == [0, 2, 4, 6]
    with pytest.raises(ValueError):
        run(FixedChunk(h=H + 1), CountingPolicy(), 1)


def test_temporal_ensembling_matches_the_offline_formula() -> None:
    coeff = 0.1
    executed = run(TemporalEnsembling(coeff=coeff), CountingPolicy(), 12)
    for t, action in enumerate(executed):
        issued = [s for s in range(t + 1) if t - s < H]  # chunks covering step t, oldest first
        w = np.exp(-coeff * np.arange(len(issued)))
        values = [100 * s + (t - s) for s in issued]
        assert action == pytest.approx(float(np.dot(w, values) / w.sum()))


def test_temporal_ensembling_resets_one_env_alone() -> None:
    strategy, policy = TemporalEnsembling(coeff=0.0), CountingPolicy()
    strategy.start(2)
    strategy.reset_env(0, 0, 1)
    strategy.reset_env(1, 0, 2)
    obs = {"x": np.zeros((2, 1))}
    for t in range(3):
        strategy.act(policy, obs, [0, 1], [t, t])
    strategy.reset_env(1, 1, 3)  # env 1 starts a new episode; env 0 keeps its history
    out = strategy.act(policy, obs, [0, 1], [3, 0])
    assert out[1, 0] == 300.0  # only the new chunk, at its index 0
    assert out[0, 0] == pytest.approx(np.mean([3, 102, 201, 300]))


def test_ensembling_with_delay_starts_from_the_first_chunk() -> None:
    executed = run(TemporalEnsembling(coeff=0.0, delay=2), CountingPolicy(), 4)
    assert executed[:2] == [0, 1]  # the first chunk covers the first d steps
    assert executed[2] == pytest.approx(2.0)  # chunk 0 (sampled at t=0) joins at t=2 with index 2
    assert executed[3] == pytest.approx(np.mean([3, 102]))


def test_ema_blends_with_the_previous_tail() -> None:
    executed = run(EMABlend(h=4, beta=0.5), CountingPolicy(), 6)
    assert executed[:4] == [0, 1, 2, 3]
    # at step 4 the previous chunk's entry 4 meets the new chunk's entry 0
    assert executed[4] == pytest.approx(0.5 * 4 + 0.5 * 100)


def tiny_policy() -> FlowPolicy:
    torch.manual_seed(0)
    policy = FlowPolicy(
        PolicyConfig(state_keys=["x"], horizon=H, head=MLPHeadConfig(hidden_dim=16)), DataSpec({"x": 1}, D)
    )
    policy.fit_normalizers(torch.randn(50, 1), torch.rand(50, D) * 2 - 1)
    return policy.eval()


def test_aac_bid_and_rtc_run_and_record() -> None:
    policy = tiny_policy()
    aac = AdaptiveChunking(num_samples=6)
    run(aac, policy, 10, num_envs=2)
    assert aac.records and all(2 <= r.chunk_size <= H and r.num_samples == 6 for r in aac.records)
    assert {"h_entropy", "xi", "bound", "entropy"} <= set(aac.records[0].extra)
    bid = BidirectionalDecoding(h=4, num_samples=6)
    run(bid, policy, 9)
    assert [r.step for r in bid.records] == [0, 4, 8]
    assert bid.records[0].extra == {"forward_contrast": False}
    weak = BidirectionalDecoding(h=4, num_samples=6, weak_policy=tiny_policy())
    run(weak, policy, 1)
    assert weak.records[0].num_samples == 12


def test_relative_chunking_runs_and_records() -> None:
    from vla.inference.strategies import RelativeChunking

    policy = tiny_policy()
    ours = RelativeChunking(num_samples=6, tau=0.5)
    run(ours, policy, 12, num_envs=2)
    assert ours.records and all(2 <= r.chunk_size <= H and r.num_samples == 6 for r in ours.records)
    assert len(ours.records[0].extra["relative_uncertainty"]) == H
    assert ours.describe() == {"kind": "relative", "num_samples": 6, "tau": 0.5, "execute": "medoid"}
    with pytest.raises(ValueError, match="execute must be one of"):
        RelativeChunking(execute="mode")


class SpreadPolicy:
    """Sample n's raw chunk is constant at VALUES[n]; the normalized chunks are zeros but for sample 4, so
    a strategy that picked its consensus in normalized units would execute sample 0."""

    horizon, action_dim = H, D
    VALUES = (0.0, 1.0, 1.1, 0.9, 5.0)  # raw medoid: sample 1

    def sample_chunks(self, obs, num_samples=1, *, seeds=None, noise=None, inpaint=None):
        batch = len(next(iter(obs.values())))
        values = torch.tensor(self.VALUES[:num_samples], dtype=torch.float64)
        raw = values.view(1, -1, 1, 1).expand(batch, num_samples, H, D).clone()
        normalized = torch.zeros_like(raw)
        normalized[:, 4:] = 1.0
        return ChunkSamples(normalized, raw)


def test_relative_chunking_executes_the_raw_medoid() -> None:
    from vla.inference.strategies import RelativeChunking

    ours = RelativeChunking(num_samples=5, tau=0.5)
    assert run(ours, SpreadPolicy(), 10, num_envs=2) == [1.0] * 10  # spread and motion constant: u flat
    assert [r.step for r in ours.records] == [0, 0, 8, 8] and {r.chunk_size for r in ours.records} == {H}
    first = RelativeChunking(num_samples=5, tau=0.5, execute="first")
    assert run(first, SpreadPolicy(), 3) == [0.0] * 3
    with pytest.raises(ValueError, match="num_samples must be >= 2"):
        RelativeChunking(num_samples=1)


def test_rtc_freezes_the_delayed_steps() -> None:
    policy, strategy = tiny_policy(), InpaintingRTC(h=4, overlap=4, delay=2)
    run(strategy, policy, 3)
    first, second = strategy.records[0], strategy.records[1]
    assert (first.step, second.step) == (0, 2) and second.extra["overlap"] == 4
    # the second chunk was sampled at step 2: its first `delay` steps equal the first chunk's steps 2, 3
    prev = strategy.prior(0, 2, normalized=True)  # now the second chunk, aligned at step 2
    assert prev is not None
    ramp = strategy.ramp(4)
    assert ramp[:2].tolist() == [0.0, 0.0] and 0 < ramp[2] < ramp[3] < 1


def test_rtc_frozen_prefix_is_exact() -> None:
    from vla.policy import Inpainting

    policy = tiny_policy()
    obs = {"x": torch.zeros(1, 1)}
    prefix = torch.full((1, 3, D), 0.3)
    out = policy.sample_chunks(obs, 2, seeds=[0], inpaint=Inpainting(prefix, torch.tensor([0.0, 0.0, 0.5])))
    torch.testing.assert_close(out.normalized[0, :, :2], prefix[:, :2].expand(2, -1, -1))
    assert not torch.allclose(out.normalized[0, :, 2], prefix[0, 2])


def test_bad_strategy_parameters_raise() -> None:
    with pytest.raises(ValueError, match="execute"):
        AdaptiveChunking(execute="median")
    with pytest.raises(ValueError, match="overlap"):
        InpaintingRTC(overlap=1, delay=2)
    with pytest.raises(ValueError, match="delay"):
        FixedChunk(delay=-1)
    with pytest.raises(ValueError, match="beta"):
        EMABlend(beta=2.0)


def test_aac_alpha_auto_uses_the_calibrated_threshold() -> None:
    from vla.inference.aac import calibrate_alpha
    from vla.lit_module import strategy_metadata

    policy = tiny_policy()
    with pytest.raises(ValueError, match="auto"):
        run(AdaptiveChunking(num_samples=4, alpha="auto"), policy, 1)
    chunks = torch.rand(40, H, D) * 2 - 1
    policy.strategy_metadata = strategy_metadata(chunks)  # what training stores in the checkpoint
    assert policy.strategy_metadata["aac_alpha"] == pytest.approx(calibrate_alpha(chunks))
    strategy = AdaptiveChunking(num_samples=4, alpha="auto")
    assert strategy.resolve_alpha(policy) == pytest.approx(policy.strategy_metadata["aac_alpha"])
    run(strategy, policy, 3)
    slow = calibrate_alpha(chunks * 0.1)
    assert slow < calibrate_alpha(chunks)  # smaller demo motions give a smaller threshold
    with pytest.raises(ValueError, match="alpha"):
        AdaptiveChunking(alpha=-1.0)
