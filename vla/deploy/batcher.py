"""One forward pass for many sessions: the `sample_chunks` calls that sessions make from their own threads
are stacked, K sessions x N samples, into one call of the policy.

A call waits at most `window_s` for company: the first request of a batch opens the window, and every
request with the same sample count and observation keys that arrives before it closes (or until
`max_rows` rows) joins. Each row keeps its own seed, so its noise (`vla.policy.noise_from_seeds`) and
hence its chunk are those the session would get alone, up to the last bits of a batched matmul. Calls
with explicit noise or inpainting (real-time chunking) run alone, in the same worker thread.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field

import numpy as np
import torch

from vla.policy import ChunkSamples, FlowPolicy


@dataclass
class _Call:
    obs: Mapping
    num_samples: int
    kwargs: dict
    rows: int
    future: Future = field(default_factory=Future)

    def key(self) -> tuple | None:
        """Calls with the same key can share a forward pass; None: this one runs alone."""
        if self.kwargs.get("noise") is not None or self.kwargs.get("inpaint") is not None:
            return None
        if self.kwargs.get("seeds") is None:
            return None
        shapes = tuple(
            (k, tuple(np.shape(v)[1:]) if not isinstance(v, list) else "list")
            for k, v in sorted(self.obs.items())
        )
        return (self.num_samples, shapes)


def _stack(values: Sequence) -> object:
    first = values[0]
    if isinstance(first, torch.Tensor):
        return torch.cat([torch.as_tensor(v) for v in values])
    if isinstance(first, list):
        return [x for v in values for x in v]
    return np.concatenate([np.asarray(v) for v in values])


class InferenceBatcher:
    """The only thread that runs the policy; sessions call `sample_chunks` on a `ServedPolicy` view."""

    def __init__(
        self,
        policy: FlowPolicy,
        window_s: float = 0.002,
        max_rows: int = 64,
        deadline_s: float | None = None,
    ) -> None:
        if window_s < 0 or max_rows < 1:
            raise ValueError(
                f"serve: batch window must be >= 0 s and max rows >= 1, got {window_s}, {max_rows}"
            )
        self.policy, self.window_s, self.max_rows = policy, window_s, max_rows
        self.deadline_s = deadline_s  # each forward pass gets this long (FlowPolicy.sample_chunks' deadline)
        self.calls: queue.SimpleQueue[_Call | None] = queue.SimpleQueue()
        self.passes = 0  # forward passes run, and the rows they carried (batching's effect, for benchmarks)
        self.rows = 0
        self._thread = threading.Thread(target=self._loop, name="vla-batcher", daemon=True)
        self._thread.start()

    def sample_chunks(self, obs: Mapping, num_samples: int = 1, **kwargs) -> ChunkSamples:
        rows = len(next(iter(obs.values())))
        call = _Call(obs, num_samples, kwargs, rows)
        self.calls.put(call)
        return call.future.result()

    def close(self) -> None:
        self.calls.put(None)
        self._thread.join(10)

    # the worker -------------------------------------------------------------------------------------
    def _loop(self) -> None:
        held: list[_Call] = []  # taken from the queue but for another batch: first in line next time
        while True:
            first = held.pop(0) if held else self.calls.get()
            if first is None:
                return
            batch, key = [first], first.key()
            if key is not None:
                deadline = time.perf_counter() + self.window_s
                rows = first.rows
                while rows < self.max_rows:
                    try:
                        nxt = self.calls.get(timeout=max(0.0, deadline - time.perf_counter()))
                    except queue.Empty:
                        break
                    if nxt is not None and nxt.key() == key and rows + nxt.rows <= self.max_rows:
                        batch.append(nxt)
                        rows += nxt.rows
                    else:
                        held.append(nxt)
                        if nxt is None:
                            break
            self._run(batch)

    def _run(self, batch: list[_Call]) -> None:
        first = batch[0]
        timing = deadline_kwargs(self.deadline_s)
        try:
            with torch.inference_mode():
                if len(batch) == 1:  # alone: its own arguments (noise, inpainting) as given
                    out = self.policy.sample_chunks(first.obs, first.num_samples, **first.kwargs, **timing)
                else:
                    obs = {k: _stack([c.obs[k] for c in batch]) for k in first.obs}
                    seeds = [int(s) for c in batch for s in c.kwargs["seeds"]]
                    out = self.policy.sample_chunks(obs, first.num_samples, seeds=seeds, **timing)
        except Exception as err:  # every waiting session gets the error, none hangs
            for call in batch:
                if not call.future.done():
                    call.future.set_exception(err)
            return
        self.passes, self.rows = self.passes + 1, self.rows + sum(c.rows for c in batch)
        if len(batch) == 1:
            first.future.set_result(out)
            return
        start = 0
        for call in batch:
            rows = slice(start, start + call.rows)
            call.future.set_result(ChunkSamples(out.normalized[rows], out.raw[rows]))
            start += call.rows


def deadline_kwargs(deadline_s: float | None) -> dict:
    """`sample_chunks`' deadline `deadline_s` from now, or nothing (no deadline: policies need not take one)."""
    return {} if deadline_s is None else {"deadline": time.monotonic() + deadline_s}


class ServedPolicy:
    """The policy as a session's strategy sees it: every attribute is the policy's, but sampling goes
    through the shared batcher when there is one, and each call runs under the inference deadline."""

    def __init__(
        self, policy: FlowPolicy, batcher: InferenceBatcher | None, deadline_s: float | None = None
    ) -> None:
        self._policy, self._batcher, self._deadline_s = policy, batcher, deadline_s

    def sample_chunks(self, obs: Mapping, num_samples: int = 1, **kwargs) -> ChunkSamples:
        if self._batcher is not None:  # the batcher times its passes itself
            return self._batcher.sample_chunks(obs, num_samples, **kwargs)
        return self._policy.sample_chunks(obs, num_samples, **kwargs, **deadline_kwargs(self._deadline_s))

    def __getattr__(self, name: str):
        return getattr(self._policy, name)
