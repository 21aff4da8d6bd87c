"""Timing helpers for the benchmark scripts (medians after warm-up, so one slow call does not count)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence

import torch

from vla.policy import FlowPolicy


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 3, sync: bool = False) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        if sync:
            torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if sync:
            torch.cuda.synchronize()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def replan_ms(policy: FlowPolicy, obs: Mapping, samples: Sequence[int], repeats: int = 20) -> list[float]:
    """Milliseconds of one `sample_chunks` call (one replan of one env) for each number of samples."""
    sync = policy.state_normalizer.offset.is_cuda
    return [
        median_ms(lambda n=n: policy.sample_chunks(obs, n, seeds=[0]), repeats, sync=sync) for n in samples
    ]
