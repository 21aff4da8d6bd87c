"""The DiT head runs its VL adapter once per distinct instruction in training: the same loss and gradients."""

from __future__ import annotations

import torch

from vla.eval.train_bench import BatchShape, bench_policy, synthetic_batch, without_distinct_rows
from vla.models.groot_head import distinct_rows

HEAD = {
    "kind": "groot",
    "hidden_dim": 32,
    "num_layers": 2,
    "num_heads": 2,
    "output_dim": 32,
    "encoder_hidden_dim": 32,
    "vl_adapter_heads": 2,
    "num_future_tokens": 2,
    "max_state_dim": 16,
}
SHAPE = BatchShape(batch=12, state_dim=9, horizon=4, tokens=5, token_dim=8, instructions=3)


def test_distinct_rows_maps_every_row_to_a_row_equal_to_it():
    tokens = torch.randn(3, 4, 2)[torch.tensor([2, 0, 2, 1, 0])]
    mask = torch.tensor([[1, 1, 0, 0], [1, 1, 1, 1], [1, 1, 1, 0]], dtype=torch.bool)[
        torch.tensor([2, 0, 2, 1, 0])
    ]
    unique, unique_mask, rows = distinct_rows(tokens, mask)
    assert len(unique) == 3
    assert torch.equal(unique[rows], tokens) and torch.equal(unique_mask[rows], mask)


def test_rows_that_differ_only_in_their_mask_stay_apart_and_all_distinct_gives_no_index():
    tokens = torch.zeros(2, 3, 2)
    mask = torch.tensor([[1, 1, 0], [1, 1, 1]], dtype=torch.bool)
    assert distinct_rows(tokens, mask)[2] is None
    assert distinct_rows(torch.randn(4, 3, 2), None)[2] is None


def loss_and_grads(policy, batch):
    policy.zero_grad(set_to_none=True)
    loss = policy.compute_loss(batch, torch.Generator().manual_seed(0))
    loss.backward()
    return loss.detach(), {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}


def test_the_loss_and_every_gradient_are_those_of_running_each_row():
    torch.manual_seed(0)
    policy = bench_policy(HEAD, SHAPE)
    batch = synthetic_batch(SHAPE)
    assert len(torch.unique(batch["obs"]["vl_tokens"].flatten(1), dim=0)) == 3  # rows repeat
    fast_loss, fast = loss_and_grads(policy, batch)
    with without_distinct_rows():
        slow_loss, slow = loss_and_grads(policy, batch)
    torch.testing.assert_close(fast_loss, slow_loss, rtol=1e-5, atol=1e-6)
    assert fast.keys() == slow.keys() and any("vl_adapter" in n for n in fast)
    for name in fast:
        torch.testing.assert_close(fast[name], slow[name], rtol=1e-4, atol=1e-6, msg=name)


def test_sampling_in_eval_mode_does_not_deduplicate():
    policy = bench_policy(HEAD, SHAPE).eval()
    batch = synthetic_batch(SHAPE)
    calls = []
    import vla.models.groot_head as groot_head

    original = groot_head.distinct_rows
    try:
        groot_head.distinct_rows = lambda *a: calls.append(1) or original(*a)
        policy.sample_chunks(batch["obs"], 2, seeds=list(range(SHAPE.batch)))
    finally:
        groot_head.distinct_rows = original
    assert not calls
