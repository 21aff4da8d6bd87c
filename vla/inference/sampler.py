"""The chunk-sampler protocol: the one thing every rollout strategy and the evaluator need from a policy.

A chunk sampler turns a batch of observation rows into N action chunks per row, `ChunkSamples(normalized,
raw)` [B, N, H, D], reproducibly: a row's chunks depend only on its seed (and its observation), never on
the batch it came in. Our `FlowPolicy` is one; `vla.deploy.remote.RemoteSampler` is one whose policy runs
elsewhere (a LeRobot policy behind scripts/serve_lerobot.py, or a vla checkpoint behind scripts/serve.py).

Required: `horizon`, `action_dim` and `sample_chunks(obs, num_samples, *, seeds=...)`. Declared, with the
defaults `SamplerInfo.of` gives a sampler that says nothing:

- `observation_keys`: the observation keys it reads (default: `state_dims`' keys, a frozen encoder's
  cameras and `instruction`);
- `deterministic`: whether its N samples of a row are all equal (ACT at inference): AAC's entropy and BID's
  consensus then have nothing to read (default false);
- `supports_noise`, `supports_inpainting`: whether `sample_chunks` takes explicit `noise` [B, N, H, D] or an
  `inpaint` prefix (`vla.policy.Inpainting`), which real-time chunking needs (default: whether its
  signature has the argument);
- `normalized_output`: whether `normalized` is the policy's own normalized action space (default true);
  false: it repeats `raw` (a served policy that returns raw chunks only).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from torch import Tensor

from vla.policy import ChunkSamples, Inpainting

__all__ = [
    "ChunkSampler",
    "ChunkSamples",
    "Inpainting",
    "SamplerInfo",
    "UnsupportedSampling",
    "require_inpainting",
]


@runtime_checkable
class ChunkSampler(Protocol):
    """N action chunks per observation row, reproducible from per-row seeds (module docstring)."""

    @property
    def horizon(self) -> int: ...

    @property
    def action_dim(self) -> int: ...

    def sample_chunks(
        self, obs: Mapping[str, Tensor | np.ndarray | list], num_samples: int = 1, *, seeds: Sequence[int]
    ) -> ChunkSamples: ...


class UnsupportedSampling(ValueError):
    """A strategy asked a sampler for something it does not offer (noise, inpainting)."""


def _takes(sampler: object, argument: str) -> bool:
    try:
        return argument in inspect.signature(sampler.sample_chunks).parameters
    except (TypeError, ValueError):  # a builtin or C-implemented callable: it declares nothing
        return False


def _default_keys(sampler: object) -> list[str]:
    """What a FlowPolicy-like sampler reads: its state keys, its encoder's cameras and the instruction."""
    keys = list(getattr(sampler, "state_dims", {}) or {})
    encoder = getattr(sampler, "encoder", None)
    if encoder is not None:
        keys += [*getattr(encoder, "camera_keys", []), "instruction"]
    return keys


@dataclass(frozen=True)
class SamplerInfo:
    """What a sampler offers, its declarations or their defaults (module docstring)."""

    horizon: int
    action_dim: int
    observation_keys: tuple[str, ...]
    deterministic: bool
    supports_noise: bool
    supports_inpainting: bool
    normalized_output: bool

    @classmethod
    def of(cls, sampler: object) -> SamplerInfo:
        if not isinstance(sampler, ChunkSampler):
            raise TypeError(
                f"{type(sampler).__name__} is not a chunk sampler: it needs horizon, action_dim and "
                "sample_chunks(obs, num_samples, seeds=...) (vla.inference.sampler.ChunkSampler)"
            )

        def declared(name: str, default: object) -> object:
            value = getattr(sampler, name, None)
            return default if value is None else value

        return cls(
            horizon=int(sampler.horizon),
            action_dim=int(sampler.action_dim),
            observation_keys=tuple(declared("observation_keys", None) or _default_keys(sampler)),
            deterministic=bool(declared("deterministic", False)),
            supports_noise=bool(declared("supports_noise", _takes(sampler, "noise"))),
            supports_inpainting=bool(declared("supports_inpainting", _takes(sampler, "inpaint"))),
            normalized_output=bool(declared("normalized_output", True)),
        )


def require_inpainting(sampler: object, strategy: str) -> None:
    """Refuse, naming the strategy and the sampler, when `sampler` cannot inpaint a known prefix."""
    if not SamplerInfo.of(sampler).supports_inpainting:
        raise UnsupportedSampling(
            f"{strategy}: real-time chunking inpaints the previous chunk's tail into the new one, and "
            f"{describe(sampler)} offers no inpainting (supports_inpainting is false): choose another "
            "strategy, or serve a policy whose sampler takes `inpaint` (vla.inference.sampler)"
        )


def describe(sampler: object) -> str:
    """A short name for messages: the sampler's own `describe_sampler()` where it has one."""
    name = getattr(sampler, "describe_sampler", None)
    return name() if callable(name) else f"the {type(sampler).__name__} policy"
