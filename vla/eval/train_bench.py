"""The cost of one training step of a flow policy's head, on synthetic batches of a real recipe's shapes.

A LIBERO low-dim recipe trains on cached instruction tokens (the frozen encoder never runs in the loop),
so the step is the head's forward, backward and AdamW update alone. That is what this times, for a head
config (e.g. `configs/model/groot_small.yaml`) at a batch's shapes (state width, tokens per instruction,
how many distinct instructions a batch holds), one variant at a time: threads, batch size, the SDPA
backend, `torch.compile`. `scripts/bench_train.py --shape libero_goal` prints the table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import nn

from vla.policy import FlowPolicy, PolicyConfig
from vla.types import DataSpec


@dataclass(frozen=True)
class BatchShape:
    """A training batch's shapes. `instructions`: how many distinct ones a batch holds (a suite's tasks)."""

    batch: int = 256
    state_dim: int = 89
    action_dim: int = 7
    horizon: int = 16
    tokens: int = 24
    token_dim: int = 384
    instructions: int = 10


class CachedTokensOnly(nn.Module):
    """Stands for a frozen text encoder whose tokens come from the feature cache: the policy needs only
    its width (the head's VL input), and training never calls it."""

    camera_keys: tuple[str, ...] = ()

    def __init__(self, out_dim: int) -> None:
        super().__init__()
        self.out_dim = out_dim

    def forward(self, *args, **kwargs):
        raise RuntimeError("a cached-token benchmark never encodes: its batches carry vl_tokens")


def bench_policy(head: dict, shape: BatchShape, num_inference_steps: int = 4) -> FlowPolicy:
    """A policy with `head`'s config over one state key of the shape's width, normalizers fitted."""
    cfg = PolicyConfig(
        state_keys=["state"],
        horizon=shape.horizon,
        num_inference_steps=num_inference_steps,
        head=dict(head),
        encoder={"kind": "text", "max_text_tokens": shape.tokens},
    )
    spec = DataSpec({"state": shape.state_dim}, shape.action_dim)
    policy = FlowPolicy(cfg, spec, encoder=CachedTokensOnly(shape.token_dim))
    gen = torch.Generator().manual_seed(0)
    policy.fit_normalizers(
        torch.randn(64, shape.state_dim, generator=gen),
        torch.rand(64, shape.action_dim, generator=gen) * 2 - 1,
    )
    return policy.train()


def synthetic_batch(shape: BatchShape, seed: int = 0) -> dict:
    """A batch as the data module gives it: each row's instruction tokens are one of `instructions`
    distinct token sets (cached per frame, so rows of one task repeat them), with their own padding."""
    gen = torch.Generator().manual_seed(seed)
    vocab = torch.randn(shape.instructions, shape.tokens, shape.token_dim, generator=gen)
    lengths = torch.randint(shape.tokens // 2, shape.tokens + 1, (shape.instructions,), generator=gen)
    masks = torch.arange(shape.tokens)[None] < lengths[:, None]
    which = torch.randint(0, shape.instructions, (shape.batch,), generator=gen)
    return {
        "obs": {
            "state": torch.randn(shape.batch, shape.state_dim, generator=gen),
            "vl_tokens": vocab[which],
            "vl_mask": masks[which],
        },
        "actions": torch.rand(shape.batch, shape.horizon, shape.action_dim, generator=gen) * 2 - 1,
        "action_mask": torch.ones(shape.batch, shape.horizon, dtype=torch.bool),
    }


@contextlib.contextmanager
def sdpa_backend(name: str | None) -> Iterator[None]:
    """`None`: torch's own choice; 'math': the unfused reference; 'flash': the fused CPU kernel."""
    if name is None:
        yield
        return
    from torch.nn.attention import SDPBackend, sdpa_kernel

    backend = {"math": SDPBackend.MATH, "flash": SDPBackend.FLASH_ATTENTION}[name]
    with sdpa_kernel([backend]):
        yield


@dataclass
class StepTiming:
    steps_per_s: float
    samples_per_s: float
    first_step_s: float  # includes compilation when compiled
    final_loss: float


def time_training_steps(
    policy: FlowPolicy,
    batch: dict,
    steps: int,
    warmup: int = 3,
    compile: bool = False,
    sdpa: str | None = None,
) -> StepTiming:
    """Steps/s of loss, backward and AdamW on one fixed batch, after `warmup` steps (the first is timed
    on its own: with `compile`, it holds the compilation)."""
    if steps < 1 or warmup < 1:
        raise ValueError(f"steps and warmup must be >= 1, got {steps} and {warmup}")
    optimizer = torch.optim.AdamW(
        policy.trainable_parameters(), lr=3e-4, weight_decay=1e-5, betas=(0.95, 0.999)
    )
    loss_fn = torch.compile(policy.compute_loss) if compile else policy.compute_loss
    gen = torch.Generator().manual_seed(0)

    def step() -> float:
        optimizer.zero_grad(set_to_none=True)
        loss = loss_fn(batch, gen)
        loss.backward()
        optimizer.step()
        return float(loss.detach())

    with sdpa_backend(sdpa):
        start = time.perf_counter()
        step()
        first = time.perf_counter() - start
        for _ in range(warmup - 1):
            step()
        start = time.perf_counter()
        for _ in range(steps):
            loss = step()
        elapsed = time.perf_counter() - start
    rate = steps / elapsed
    return StepTiming(rate, rate * len(batch["actions"]), first, loss)


@contextlib.contextmanager
def without_distinct_rows() -> Iterator[None]:
    """The head as it was before it ran its VL adapter once per distinct instruction (for the table's
    'before' rows): every row of the batch goes through the adapter."""
    from unittest import mock

    with mock.patch("vla.models.groot_head.distinct_rows", lambda tokens, mask: (tokens, mask, None)):
        yield


@dataclass(frozen=True)
class Variant:
    name: str
    threads: int
    batch: int = 256
    distinct_rows: bool = True
    sdpa: str | None = None
    compile: bool = False


def run_variant(variant: Variant, head: dict, shape: BatchShape, steps: int, warmup: int = 3) -> StepTiming:
    """One row of the table, on a fresh policy (so no variant inherits another's compiled graphs)."""
    torch.set_num_threads(variant.threads)
    torch.manual_seed(0)
    shape = dataclasses.replace(shape, batch=variant.batch)
    policy = bench_policy(head, shape)
    batch = synthetic_batch(shape)
    rows = contextlib.nullcontext() if variant.distinct_rows else without_distinct_rows()
    with rows:
        return time_training_steps(
            policy, batch, steps, warmup=warmup, compile=variant.compile, sdpa=variant.sdpa
        )
