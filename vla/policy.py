"""FlowPolicy: observation -> conditioning -> flow-matching head -> action chunks.

The policy owns its normalizers (fitted on the training data, saved in the checkpoint) so that an
evaluation can never pair a checkpoint with the wrong statistics.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from vla.envs.features import refuse_raw
from vla.models.encoders.base import EncoderConfig
from vla.models.flow_matching import euler_integrate, interpolate, sample_flow_time
from vla.models.heads import HeadConfig, build_head, head_config
from vla.models.mlp_head import MLPHeadConfig
from vla.models.normalizer import Normalizer
from vla.types import DataSpec
from vla.utils.config import build_dataclass
from vla.utils.limits import MAX_EMBODIMENTS, MAX_HORIZON, MAX_INFERENCE_STEPS, check_count


@dataclass
class PolicyConfig:
    """What the policy observes and predicts. Dimensions of the inputs come from the data. `state_keys`
    name the env kinds' canonical features (vla.envs.features), never the simulator's raw keys."""

    state_keys: list[str] = field(
        default_factory=lambda: ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]
    )
    horizon: int = 16
    num_inference_steps: int = 4
    norm_mode: str = "min_max"
    head: HeadConfig = field(default_factory=MLPHeadConfig)
    # a frozen VL encoder: its fields, or the EncoderConfig Hydra builds from a model/encoder file; or none
    encoder: dict | EncoderConfig | None = None
    embodiment_id: int = 0  # which per-embodiment bank of the head this data uses

    def __post_init__(self) -> None:
        self.head = head_config(self.head)
        if self.encoder is not None:
            self.encoder = asdict(build_dataclass(EncoderConfig, self.encoder, "model.policy.encoder"))
        self.state_keys = list(self.state_keys)
        if not self.state_keys:
            raise ValueError("PolicyConfig.state_keys must name at least one observation key")
        refuse_raw(self.state_keys, "model.policy.state_keys")
        check_count("PolicyConfig", "horizon", self.horizon, MAX_HORIZON)
        check_count("PolicyConfig", "num_inference_steps", self.num_inference_steps, MAX_INFERENCE_STEPS)
        check_count("PolicyConfig", "embodiment_id", self.embodiment_id, MAX_EMBODIMENTS - 1, minimum=0)
        if self.norm_mode not in ("min_max", "mean_std"):
            raise ValueError(
                f"PolicyConfig.norm_mode must be 'min_max' or 'mean_std', got {self.norm_mode!r}"
            )


@dataclass
class Inpainting:
    """A known prefix for real-time chunking: x_0[:, :, :P] = prefix, and each Euler step's velocity
    is scaled per step by `weights` (0 = frozen, 1 = free), as the strategy contract defines."""

    prefix: Tensor  # [B, P, D], normalized
    weights: Tensor  # [P] or [B, P], in [0, 1]

    def apply(self, noise: Tensor) -> tuple[Tensor, Tensor]:
        batch, _, horizon, dim = noise.shape
        p = self.prefix.shape[1]
        if (
            self.prefix.dim() != 3
            or self.prefix.shape[0] != batch
            or self.prefix.shape[2] != dim
            or p > horizon
        ):
            raise ValueError(
                f"inpaint prefix has shape {tuple(self.prefix.shape)}, expected [{batch}, P<={horizon}, {dim}]"
            )
        w = self.weights.to(noise).expand(batch, p)
        x0 = noise.clone()
        x0[:, :, :p] = self.prefix.to(noise)[:, None]
        weights = torch.ones(batch, 1, horizon, 1, dtype=noise.dtype, device=noise.device)
        weights[:, 0, :p, 0] = w
        return x0, weights


# how far past the training actions' range an executed action may go, in half-widths of that range (1: the
# range doubled about its centre): a trained flow head's chunks overshoot it a little; an action beyond this
# comes from a policy gone wrong (an edited checkpoint, a diverged training)
ACTION_MARGIN = 1.0


class InferenceDeadline(RuntimeError):
    """Sampling ran past the deadline its caller set (a server's inference deadline)."""


class ChunkSamples(NamedTuple):
    normalized: Tensor  # [B, N, H, D] in the head's output space
    raw: Tensor  # [B, N, H, D] in the env's action space


def noise_from_seeds(seeds: Sequence[int], num_samples: int, horizon: int, action_dim: int) -> Tensor:
    """Per-row Gaussian noise [B, N, H, D]: a row's draw depends only on its seed, not on the batch."""
    rows = [
        torch.randn(num_samples, horizon, action_dim, generator=torch.Generator().manual_seed(int(s)))
        for s in seeds
    ]
    return torch.stack(rows)


class FlowPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig, spec: DataSpec, encoder: nn.Module | None = None) -> None:
        """`encoder`: the frozen encoder built from `cfg.encoder`, when the caller already has it (the
        training side builds it first, to feed the data module's feature cache)."""
        super().__init__()
        missing = [k for k in cfg.state_keys if k not in spec.state_dims]
        if missing:
            raise ValueError(f"state keys {missing} are not in the data (it has {sorted(spec.state_dims)})")
        self.cfg, self.spec = cfg, spec
        self.state_dims = {k: spec.state_dims[k] for k in cfg.state_keys}
        state_dim = sum(self.state_dims.values())
        self.state_normalizer = Normalizer(state_dim, cfg.norm_mode)
        # what inference strategies calibrated on the training data (e.g. AAC's alpha), saved beside the
        # weights in the checkpoint; the policy only carries it
        self.strategy_metadata: dict[str, float] = {}
        self.action_normalizer = Normalizer(spec.action_dim, cfg.norm_mode)
        self.action_margin = ACTION_MARGIN  # of the bounds a server holds replies to (`action_bounds`)
        self.encoder = None
        if cfg.encoder is not None:
            from vla.models.encoders import build_encoder

            self.encoder = encoder if encoder is not None else build_encoder(cfg.encoder)
            # frozen and rebuilt from its config: its weights stay out of checkpoints
            self.encoder._register_state_dict_hook(_drop_own_keys)
            self.encoder._register_load_state_dict_pre_hook(_keep_own_weights, with_module=True)
        vl_dim = self.encoder.out_dim if self.encoder is not None else None
        self.head = build_head(cfg.head, state_dim, vl_dim, cfg.horizon, spec.action_dim)

    @property
    def horizon(self) -> int:
        return self.cfg.horizon

    @property
    def action_dim(self) -> int:
        return self.spec.action_dim

    # the chunk-sampler protocol (vla.inference.sampler.ChunkSampler): N noise draws give N different
    # chunks, and sampling takes explicit noise and an inpainted prefix (real-time chunking)
    deterministic, supports_noise, supports_inpainting, normalized_output = False, True, True, True

    @property
    def observation_keys(self) -> list[str]:
        """What sampling reads: the state keys, and a frozen encoder's cameras and the instruction."""
        extra = [*self.encoder.camera_keys, "instruction"] if self.encoder is not None else []
        return [*self.state_dims, *extra]

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The raw actions the robot may be sent (float32 low, high): the training actions' range widened by
        `action_margin` (`Normalizer.bounds`). The server checks every reply against them and announces them,
        so the robot side can check again before it executes."""
        low, high = self.action_normalizer.bounds(self.action_margin)
        return low.cpu().numpy().astype(np.float32), high.cpu().numpy().astype(np.float32)

    def fit_normalizers(self, states: Tensor, actions: Tensor) -> None:
        """Statistics of the training data."""
        self.state_normalizer.fit(states)
        self.action_normalizer.fit(actions)

    def state_vector(self, obs: Mapping[str, Tensor | np.ndarray]) -> Tensor:
        """Concatenate the configured keys of a batched obs dict into [B, state_dim], checking shapes."""
        parts = []
        for key, dim in self.state_dims.items():
            if key not in obs:
                raise ValueError(f"observation lacks key {key!r} (has {sorted(obs)})")
            value = torch.as_tensor(obs[key], dtype=torch.float32, device=self.state_normalizer.offset.device)
            if value.dim() != 2 or value.shape[-1] > dim:
                raise ValueError(f"observation {key!r} has shape {tuple(value.shape)}, expected [B, {dim}]")
            if value.shape[-1] < dim:  # a task with a narrower object state: zero-padded as in training
                value = torch.nn.functional.pad(value, (0, dim - value.shape[-1]))
            parts.append(value)
        return torch.cat(parts, dim=-1)

    def context(self, obs: Mapping[str, Tensor | np.ndarray]):
        """Everything the head needs from one observation, computed once for all N samples."""
        state = self.state_normalizer.normalize(self.state_vector(obs))
        embodiment = torch.full(
            (state.shape[0],), self.cfg.embodiment_id, dtype=torch.long, device=state.device
        )
        tokens, mask = self.vl_tokens(obs)
        return self.head.prepare(state, tokens, mask, embodiment=embodiment)

    def vl_tokens(self, obs: Mapping) -> tuple[Tensor | None, Tensor | None]:
        """Frozen VL tokens: precomputed (`vl_tokens`, `vl_mask` from the feature cache) or encoded now."""
        if self.encoder is None:
            return None, None
        device = self.state_normalizer.offset.device
        if "vl_tokens" in obs:
            tokens = torch.as_tensor(obs["vl_tokens"], device=device)
            mask = obs.get("vl_mask")
            return tokens, None if mask is None else torch.as_tensor(mask, device=device, dtype=torch.bool)
        if "instruction" not in obs:
            raise ValueError(f"observation lacks key 'instruction' (the encoder needs it; has {sorted(obs)})")
        missing = [k for k in self.encoder.camera_keys if k not in obs]
        if missing:
            raise ValueError(f"observation lacks camera key(s) {missing} (has {sorted(obs)})")
        out = self.encoder(
            {k: obs[k] for k in self.encoder.camera_keys}, [str(s) for s in obs["instruction"]]
        )
        return out.tokens, out.mask

    def compute_loss(self, batch: Mapping[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        """Flow-matching MSE on normalized actions; padded steps past the episode end are masked out."""
        ctx = self.context(batch["obs"])
        actions = self.action_normalizer.normalize(batch["actions"])[:, None]  # [B, 1, H, D]
        noise = torch.randn(actions.shape, generator=generator, device=actions.device)
        t = sample_flow_time(actions.shape[0], device=actions.device, generator=generator)
        x_t, target = interpolate(actions, noise, t)
        err = (self.head.velocity(x_t, t, ctx) - target)[:, 0] ** 2
        mask = batch.get("action_mask")
        if mask is None:
            return err.mean()
        mask = mask.to(err.dtype)[..., None].expand_as(err)
        return (err * mask).sum() / mask.sum().clamp_min(1.0)

    @torch.no_grad()
    def sample_chunks(
        self,
        obs: Mapping[str, Tensor | np.ndarray],
        num_samples: int = 1,
        *,
        noise: Tensor | None = None,
        seeds: Sequence[int] | None = None,
        inpaint: Inpainting | None = None,
        deadline: float | None = None,
    ) -> ChunkSamples:
        """N candidate chunks per observation; encoder, adapter and cross-attention keys run once.

        Reproducibility: pass `seeds` (one per batch row) or explicit `noise` [B, N, H, D].
        `inpaint` fixes a prefix of known (normalized) actions, for real-time chunking.
        `deadline` (a `time.monotonic()` instant): past it, the next Euler step raises InferenceDeadline
        instead of running, so a server's inference thread is never held by one call.
        """
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        ctx = self.context(obs)
        batch = len(next(iter(obs.values())))
        shape = (batch, num_samples, self.horizon, self.action_dim)
        if noise is None:
            if seeds is not None:
                if len(seeds) != batch:
                    raise ValueError(f"seeds has {len(seeds)} entries for a batch of {batch}")
                noise = noise_from_seeds(seeds, num_samples, self.horizon, self.action_dim)
            else:
                noise = torch.randn(shape)
        if tuple(noise.shape) != shape:
            raise ValueError(f"noise has shape {tuple(noise.shape)}, expected {shape}")
        device = self.state_normalizer.offset.device
        x0, weights = noise.to(device), None
        if inpaint is not None:
            x0, weights = inpaint.apply(x0)

        def velocity(x: Tensor, t: Tensor) -> Tensor:
            if deadline is not None and time.monotonic() > deadline:
                raise InferenceDeadline(
                    f"sampling ran past its deadline at flow time {float(t[0]):.3f} "
                    f"({self.cfg.num_inference_steps} Euler steps): stopped, no chunk"
                )
            v = self.head.velocity(x, t, ctx)
            return v if weights is None else v * weights

        normalized = euler_integrate(velocity, x0, self.cfg.num_inference_steps)
        return ChunkSamples(normalized, self.action_normalizer.unnormalize(normalized))

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def export_config(self) -> dict:
        return {"policy": asdict(self.cfg), "spec": asdict(self.spec)}

    @classmethod
    def from_config(cls, payload: Mapping) -> FlowPolicy:
        return cls(PolicyConfig(**payload["policy"]), DataSpec(**payload["spec"]))


def _drop_own_keys(module: nn.Module, state_dict: dict, prefix: str, local_metadata) -> None:
    for key in [k for k in state_dict if k.startswith(prefix)]:
        del state_dict[key]


def _keep_own_weights(module: nn.Module, state_dict: dict, prefix: str, *args) -> None:
    """Checkpoints carry no encoder weights: keep the ones rebuilt from the config."""
    for mod_name, mod in module.named_modules():
        base = f"{prefix}{mod_name}." if mod_name else prefix
        tensors = dict(mod._parameters)
        tensors.update({k: v for k, v in mod._buffers.items() if k not in mod._non_persistent_buffers_set})
        for name, value in tensors.items():
            if value is not None:
                state_dict.setdefault(base + name, value)
