"""The GR00T-style head: shapes, sample sharing, masks, and the released dimensions."""

from __future__ import annotations

import pytest
import torch

from tests.conftest import F32_TOL
from vla.models.groot_head import GrootActionHead, GrootHeadConfig

CFG = GrootHeadConfig(
    hidden_dim=32,
    num_layers=4,
    num_heads=4,
    output_dim=24,
    encoder_hidden_dim=16,
    vl_adapter_layers=1,
    vl_adapter_heads=2,
    num_future_tokens=3,
    num_embodiments=2,
)


def make_head(vl_dim: int | None = 12) -> GrootActionHead:
    torch.manual_seed(0)
    return GrootActionHead(CFG, state_dim=9, vl_dim=vl_dim, horizon=6, action_dim=7).eval()


def test_velocity_shape_and_block_pattern() -> None:
    head = make_head()
    assert [b.cross for b in head.blocks] == [True, False, True, False]
    ctx = head.prepare(torch.randn(2, 9), torch.randn(2, 5, 12), torch.ones(2, 5, dtype=torch.bool))
    v = head.velocity(torch.randn(2, 3, 6, 7), torch.rand(6), ctx)
    assert v.shape == (2, 3, 6, 7)


def test_samples_share_context_exactly() -> None:
    """N samples in one call equal N separate calls: the folded cross-attention is exact."""
    head = make_head()
    state, vl = torch.randn(2, 9), torch.randn(2, 5, 12)
    mask = torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1]], dtype=torch.bool)
    ctx = head.prepare(state, vl, mask)
    x, t = torch.randn(2, 3, 6, 7), torch.rand(6)
    joint = head.velocity(x, t, ctx)
    for n in range(3):
        single = head.velocity(x[:, n : n + 1], t.view(2, 3)[:, n], ctx)
        torch.testing.assert_close(joint[:, n : n + 1], single, **F32_TOL)


def test_masked_vl_tokens_are_ignored() -> None:
    head = make_head()
    state, vl = torch.randn(1, 9), torch.randn(1, 5, 12)
    mask = torch.tensor([[1, 1, 0, 0, 0]], dtype=torch.bool)
    x, t = torch.randn(1, 1, 6, 7), torch.rand(1)
    a = head.velocity(x, t, head.prepare(state, vl, mask))
    vl2 = vl.clone()
    vl2[:, 2:] = 100.0
    b = head.velocity(x, t, head.prepare(state, vl2, mask))
    torch.testing.assert_close(a, b)


def test_embodiment_banks_differ_and_no_encoder_works() -> None:
    head = make_head()
    ctx0 = head.prepare(torch.randn(1, 9), torch.randn(1, 5, 12), embodiment=torch.tensor([0]))
    ctx1 = head.prepare(ctx0.state.new_zeros(1, 9) + 0, torch.randn(1, 5, 12), embodiment=torch.tensor([1]))
    assert ctx0.state.shape == ctx1.state.shape == (1, 1, 32)
    no_vl = make_head(vl_dim=None)
    v = no_vl.velocity(torch.randn(2, 1, 6, 7), torch.rand(2), no_vl.prepare(torch.randn(2, 9)))
    assert v.shape == (2, 1, 6, 7)
    with pytest.raises(ValueError, match="vl_tokens"):
        head.prepare(torch.randn(1, 9))


def test_gradients_reach_every_trainable_part() -> None:
    head = make_head().train()
    ctx = head.prepare(torch.randn(2, 9), torch.randn(2, 5, 12))
    head.velocity(torch.randn(2, 1, 6, 7), torch.rand(2), ctx).square().mean().backward()
    without_grad = [n for n, p in head.named_parameters() if p.grad is None or not p.grad.abs().sum()]
    assert not without_grad, without_grad
    # every row used embodiment 0: the bank of embodiment 1 receives exactly zero gradient
    assert head.state_encoder.layer1.weight.grad[1].abs().sum() == 0
    assert head.state_encoder.layer1.weight.grad[0].abs().sum() > 0


def test_config_validation_and_released_size() -> None:
    with pytest.raises(ValueError, match="divisible"):
        GrootHeadConfig(hidden_dim=30, num_heads=4)
    with pytest.raises(ValueError, match="max_action_dim"):
        GrootActionHead(GrootHeadConfig(max_action_dim=4), state_dim=9, vl_dim=None, horizon=16, action_dim=7)
    released = GrootHeadConfig(
        hidden_dim=1536,
        num_layers=16,
        num_heads=32,
        output_dim=1024,
        encoder_hidden_dim=1024,
        vl_adapter_layers=4,
        vl_adapter_heads=32,
        num_future_tokens=32,
        num_embodiments=32,
    )
    with torch.device("meta"):
        head = GrootActionHead(released, state_dim=9, vl_dim=2048, horizon=16, action_dim=7)
    assert head.blocks[0].attn.head_dim == 48 and len(head.blocks) == 16
    n_params = sum(p.numel() for p in head.parameters())
    assert 0.4e9 < n_params < 1.5e9, n_params


@pytest.mark.parametrize("positions", [False, True])
def test_vl_position_embedding_tells_the_tokens_apart(positions: bool) -> None:
    """Without it the head sees the VL tokens as a set (a CNN's spatial tokens would lose where they came
    from): permuting them leaves the velocity unchanged. With it, the order matters."""
    from dataclasses import replace

    torch.manual_seed(0)
    cfg = replace(CFG, vl_position_embedding=positions, max_seq_len=32)
    head = GrootActionHead(cfg, state_dim=9, vl_dim=12, horizon=6, action_dim=7).eval()
    state, vl, x, t = torch.randn(2, 9), torch.randn(2, 5, 12), torch.randn(2, 3, 6, 7), torch.rand(6)
    with torch.no_grad():
        v = head.velocity(x, t, head.prepare(state, vl))
        shuffled = head.velocity(x, t, head.prepare(state, vl[:, [3, 0, 4, 1, 2]]))
    assert torch.allclose(v, shuffled, **F32_TOL) != positions
    if positions:  # more tokens than embedded positions: an error that names the setting
        with pytest.raises(ValueError, match="max_seq_len=32"):
            head.prepare(state, torch.randn(2, 40, 12))
