"""The rollout strategies: fixed chunks, the EMA blend, BID, AAC, RTC and ACT's temporal ensembling, each
built on a pure kernel (vla.inference.{aac,bid,ensemble}) and the machinery of vla.inference.base. Each
takes any chunk sampler (vla.inference.sampler); RTC refuses one that cannot inpaint."""

from __future__ import annotations

import time
import warnings
from collections import deque

import numpy as np
import torch
from torch import Tensor

from vla.inference.aac import aac_diagnostics
from vla.inference.base import (
    Choice,
    ChunkQueueStrategy,
    RolloutStrategy,
    check_h,
    group_by_prior,
    make_choices,
    take_rows,
)
from vla.inference.bid import bid_select
from vla.inference.ensemble import TemporalEnsembler, ema_blend
from vla.inference.relative import medoid_index, relative_chunk_size
from vla.inference.sampler import ChunkSampler, ChunkSamples, Inpainting, require_inpainting
from vla.types import ReplanRecord

__all__ = [
    "AdaptiveChunking",
    "BidirectionalDecoding",
    "Choice",
    "ChunkQueueStrategy",
    "EMABlend",
    "FixedChunk",
    "InpaintingRTC",
    "RelativeChunking",
    "RolloutStrategy",
    "TemporalEnsembling",
    "take_rows",
]


class FixedChunk(ChunkQueueStrategy):
    """Execute the first h actions of one sampled chunk, then replan (h = H is GR00T's default)."""

    kind = "fixed"

    def __init__(self, h: int = 16, delay: int = 0, name: str | None = None) -> None:
        super().__init__(1, delay)
        if h < 1:
            raise ValueError(f"fixed strategy needs h >= 1, got {h}")
        self.h = h
        self.name = name or f"fixed_h{h}"

    def choose(self, policy, obs, envs, steps, seeds):
        samples = policy.sample_chunks(obs, 1, seeds=seeds)
        check_h(self.name, self.h, samples.raw.shape[2])
        return make_choices(samples, [0] * len(envs), [self.h] * len(envs))


class EMABlend(ChunkQueueStrategy):
    """BID's EMA baseline: blend the new chunk with the previous chunk's remaining steps, execute h."""

    kind = "ema"

    def __init__(self, h: int = 8, beta: float = 0.5, delay: int = 0, name: str = "ema") -> None:
        super().__init__(1, delay)
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"ema: beta must be in [0, 1], got {beta}")
        self.h, self.beta, self.name = h, beta, name

    def choose(self, policy, obs, envs, steps, seeds):
        samples = policy.sample_chunks(obs, 1, seeds=seeds)
        check_h(self.name, self.h, samples.raw.shape[2])
        raw = samples.raw[:, 0]
        blended = raw.clone()
        for rows in group_by_prior(self, envs, steps):  # envs with the same prior length in one call
            prior = [self.prior(envs[r], steps[r]) for r in rows]
            prior_t = None if prior[0] is None else torch.as_tensor(np.stack(prior), dtype=raw.dtype)
            blended[rows] = ema_blend(raw[rows], prior_t, beta=self.beta)
        out = ChunkSamples(samples.normalized, blended[:, None])
        return make_choices(out, [0] * len(envs), [self.h] * len(envs))


class BidirectionalDecoding(ChunkQueueStrategy):
    """BID: N strong (and N weak) samples; backward coherence with the previous chunk, forward contrast."""

    kind = "bid"

    def __init__(
        self,
        h: int = 8,
        num_samples: int = 15,
        num_mode: int = 3,
        beta: float = 0.5,
        weak_policy: ChunkSampler | None = None,
        weak_checkpoint: str | None = None,
        delay: int = 0,
        name: str = "bid",
    ) -> None:
        super().__init__(num_samples, delay)
        self.h, self.num_mode, self.beta, self.weak_policy, self.name = h, num_mode, beta, weak_policy, name
        self.weak_checkpoint = weak_checkpoint

    def start(self, num_envs: int) -> None:
        super().start(num_envs)
        from vla.persist.load import can_load, load_any  # models load only where a strategy starts

        if self.weak_policy is None and can_load(self.weak_checkpoint):  # a .ckpt appears early in training
            self.weak_policy = load_any(self.weak_checkpoint)  # or a pretrained dir, or a hub id
        if self.weak_policy is None:
            where = f"{self.weak_checkpoint} does not exist (yet)" if self.weak_checkpoint else "none is set"
            warnings.warn(
                f"{self.name}: running WITHOUT a weak policy ({where}): no forward contrast, half the "
                f"samples per replan; its records say forward_contrast: false",
                stacklevel=2,
            )

    @property
    def samples_per_replan(self) -> int:
        return self.num_samples * (2 if self.weak_policy is not None else 1)

    def choose(self, policy, obs, envs, steps, seeds):
        strong = policy.sample_chunks(obs, self.num_samples, seeds=seeds)
        check_h(self.name, self.h, strong.raw.shape[2])
        weak = None
        if self.weak_policy is not None:
            weak = self.weak_policy.sample_chunks(obs, self.num_samples, seeds=[s + 1 for s in seeds]).raw
        index = torch.zeros(len(envs), dtype=torch.long)
        for rows in group_by_prior(self, envs, steps):
            prior = [self.prior(envs[r], steps[r]) for r in rows]
            prior_t = None if prior[0] is None else torch.as_tensor(np.stack(prior), dtype=strong.raw.dtype)
            index[rows] = bid_select(
                strong.raw[rows],
                None if weak is None else weak[rows],
                prior_t,
                beta=self.beta,
                num_mode=self.num_mode,
            )
        extra = {"forward_contrast": weak is not None}
        return make_choices(strong, index, [self.h] * len(envs), [dict(extra) for _ in envs])


def gripper_phase(chunk: Tensor) -> str:
    """What the executed chunk [H, 7] does with the gripper (g > 0 closes): `approach` (open throughout),
    `contact` (it opens or closes within the chunk) or `transport` (closed throughout). A task-free proxy
    for the phase, so entropy profiles can be read near contact."""
    closed = chunk[:, 6] > 0
    return "transport" if bool(closed.all()) else "approach" if not bool(closed.any()) else "contact"


class AdaptiveChunking(ChunkQueueStrategy):
    """AAC: N samples; h* from the action entropy and the motion bound; execute the chosen sample's first h*."""

    kind = "aac"

    EXECUTE = ("first", "mean", "bid")

    def __init__(
        self,
        num_samples: int = 20,
        alpha: float = 3.0,
        gripper_weight: float = 0.2,
        min_chunk: int = 2,
        execute: str = "first",
        delay: int = 0,
        name: str = "aac",
    ) -> None:
        super().__init__(num_samples, delay)
        if execute not in self.EXECUTE:
            raise ValueError(f"aac: execute must be one of {self.EXECUTE}, got {execute!r}")
        if alpha != "auto" and not (isinstance(alpha, int | float) and alpha > 0):
            raise ValueError(f"aac: alpha must be a positive number or 'auto', got {alpha!r}")
        self.alpha, self.gripper_weight, self.min_chunk = alpha, gripper_weight, min_chunk
        self.execute, self.name = execute, name

    def resolve_alpha(self, policy: ChunkSampler) -> float:
        """`alpha: auto` reads the threshold calibrated on the training demos, stored in the checkpoint."""
        if self.alpha != "auto":
            return float(self.alpha)
        value = float(getattr(policy, "strategy_metadata", {}).get("aac_alpha", float("nan")))
        if not np.isfinite(value):
            raise ValueError(
                "aac: alpha='auto' needs a policy trained with this version (its checkpoint has no "
                "calibrated aac_alpha in strategy_metadata)"
            )
        return value

    def choose(self, policy, obs, envs, steps, seeds):
        samples = policy.sample_chunks(obs, self.num_samples, seeds=seeds)
        diag = aac_diagnostics(
            samples.normalized,
            samples.raw,
            alpha=self.resolve_alpha(policy),
            gripper_weight=self.gripper_weight,
            min_chunk=self.min_chunk,
        )
        if self.execute == "first":
            index = torch.zeros(len(envs), dtype=torch.long)
        elif self.execute == "mean":
            dist = (samples.raw - samples.raw.mean(1, keepdim=True)).norm(dim=-1).mean(-1)  # [B, N]
            index = dist.argmin(1)
        else:
            index = bid_select(samples.raw, None, None)
        extras = [
            {
                "h_entropy": int(diag.h_entropy[b]),
                "xi": int(diag.xi[b]),
                "bound": "xi" if diag.xi[b] >= diag.h_entropy[b] else "entropy",
                "entropy": [round(float(e), 4) for e in diag.entropy[b]],
                **({"phase": gripper_phase(samples.raw[b, index[b]])} if samples.raw.shape[-1] == 7 else {}),
            }
            for b in range(len(envs))
        ]
        return make_choices(samples, index, diag.chunk_size.tolist(), extras)


class InpaintingRTC(ChunkQueueStrategy):
    """Real-time chunking by inpainting: the new chunk starts from the previous chunk's tail (frozen for
    the delay, then ramped to the policy over the overlap), so consecutive chunks join smoothly."""

    kind = "rtc"

    def __init__(
        self, h: int = 8, overlap: int = 4, rho: float = 6.0, delay: int = 0, name: str = "rtc"
    ) -> None:
        super().__init__(1, delay)
        if overlap < delay:
            raise ValueError(f"rtc: overlap={overlap} must be >= delay={delay} (frozen steps lie inside it)")
        self.h, self.overlap, self.rho, self.name = h, overlap, rho, name

    def ramp(self, overlap: int) -> Tensor:
        """m[i]: 0 for the frozen (delayed) steps, r(u) over the rest of the overlap."""
        frozen = min(self.delay, overlap)
        free = overlap - frozen
        u = torch.arange(1, free + 1, dtype=torch.float64) / (
            free + 1
        )  # evenly spaced strictly inside (0, 1)
        r = (1 - torch.exp(-self.rho * u)) / (1 - np.exp(-self.rho))
        return torch.cat([torch.zeros(frozen, dtype=torch.float64), r])

    def choose(self, policy, obs, envs, steps, seeds):
        require_inpainting(policy, self.name)  # before the first chunk, which needs no prefix yet
        groups: dict[int, list[int]] = {}
        for row, (env, step) in enumerate(zip(envs, steps, strict=True)):
            prev = self.prior(env, step, normalized=True)
            groups.setdefault(0 if prev is None else min(self.overlap, len(prev)), []).append(row)
        choices: list[Choice | None] = [None] * len(envs)
        for overlap, rows in groups.items():
            sub_obs = take_rows(obs, rows)
            inpaint = None
            if overlap:
                prefix = np.stack([self.prior(envs[r], steps[r], normalized=True)[:overlap] for r in rows])
                inpaint = Inpainting(torch.as_tensor(prefix, dtype=torch.float32), self.ramp(overlap))
            samples = policy.sample_chunks(sub_obs, 1, seeds=[seeds[r] for r in rows], inpaint=inpaint)
            check_h(self.name, self.h, samples.raw.shape[2])
            for r, choice in zip(
                rows, make_choices(samples, [0] * len(rows), [self.h] * len(rows)), strict=True
            ):
                choice.extra = {"overlap": overlap}
                choices[r] = choice
        return choices


class TemporalEnsembling(RolloutStrategy):
    """ACT's temporal ensembling: query every step, execute the weighted mean of all chunks covering it.

    With a delay d, the chunk sampled at step t joins the ensemble at step t + d, its first d actions
    dropped; until the first delayed chunk arrives the episode's first chunk is executed as is.
    """

    kind = "ensemble"

    def __init__(self, coeff: float = 0.01, delay: int = 0, name: str = "ensemble") -> None:
        super().__init__(1, delay)
        self.coeff, self.name = coeff, name

    def start(self, num_envs: int) -> None:
        super().start(num_envs)
        self.ensembler: TemporalEnsembler | None = None
        self.pending: list[deque] = [deque() for _ in range(num_envs)]
        self.first: list[Tensor | None] = [None] * num_envs

    def reset_env(self, env: int, episode: int, episode_seed: int) -> None:
        super().reset_env(env, episode, episode_seed)
        self.pending[env].clear()
        self.first[env] = None
        if self.ensembler is not None:
            self.ensembler.reset(torch.arange(self.num_envs) == env)

    def act(self, policy, obs, active, steps):
        seeds = self.replan_seeds(active)
        start = time.perf_counter()
        samples = policy.sample_chunks(obs, 1, seeds=seeds).raw[:, 0].to(torch.float64)  # [A, H, D]
        horizon, dim = samples.shape[1:]
        if self.delay >= horizon:
            raise ValueError(f"{self.name}: delay={self.delay} must be < the policy horizon {horizon}")
        if self.ensembler is None:
            self.ensembler = TemporalEnsembler(horizon - self.delay, self.coeff)
        ms = (time.perf_counter() - start) * 1000 / len(active)
        chunk = torch.zeros(self.num_envs, horizon - self.delay, dim, dtype=torch.float64)
        ready = torch.zeros(self.num_envs, dtype=torch.bool)
        for j, env in enumerate(active):
            if self.first[env] is None:
                self.first[env] = samples[j]
            self.pending[env].append(samples[j, self.delay :])
            if len(self.pending[env]) > self.delay:
                chunk[env], ready[env] = self.pending[env].popleft(), True
            self.records.append(ReplanRecord(env, self.episode[env], self.inference[env], steps[j], 1, 1, ms))
            self.inference[env] += 1
        ensembled = self.ensembler.update(chunk)
        self.ensembler.reset(~ready)  # rows without a ready chunk (idle envs, first d steps) keep no history
        return np.stack(
            [
                (ensembled[env] if ready[env] else self.first[env][steps[j]]).numpy()
                for j, env in enumerate(active)
            ]
        )


class RelativeChunking(ChunkQueueStrategy):
    """Ours (issue #14): N samples; execute until their spread *relative to the planned motion* has risen
    by `tau` nats since the first step (vla.inference.relative), so deceleration near a target is not
    read as confidence; execute the medoid (a consensus) or sample 0."""

    kind = "relative"
    EXECUTE = ("medoid", "first")

    def __init__(
        self,
        num_samples: int = 20,
        tau: float = 1.0,
        min_chunk: int = 2,
        execute: str = "medoid",
        eps_motion: float = 1e-2,
        delay: int = 0,
        name: str = "relative",
    ) -> None:
        super().__init__(num_samples, delay)
        if num_samples < 2:
            raise ValueError(f"{name}: num_samples must be >= 2 (the spread of one sample is undefined)")
        if execute not in self.EXECUTE:
            raise ValueError(f"{name}: execute must be one of {self.EXECUTE}, got {execute!r}")
        self.tau, self.min_chunk, self.execute, self.eps_motion, self.name = (
            float(tau),
            int(min_chunk),
            execute,
            float(eps_motion),
            name,
        )

    def choose(self, policy, obs, envs, steps, seeds):
        samples = policy.sample_chunks(obs, self.num_samples, seeds=seeds)
        sizes, u = relative_chunk_size(
            samples.raw, tau=self.tau, min_chunk=self.min_chunk, eps_motion=self.eps_motion
        )
        if self.execute == "medoid":
            index = medoid_index(samples.raw, sizes)  # the consensus over the steps that will run
        else:
            index = torch.zeros(len(envs), dtype=torch.long)
        extras = [{"relative_uncertainty": [round(float(v), 4) for v in u[b]]} for b in range(len(envs))]
        return make_choices(samples, index, sizes.tolist(), extras)
