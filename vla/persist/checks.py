"""A policy from a file's payload and weights, checked the same way for every format before memory is
spent and before it can act.

A payload in a checkpoint or a pretrained directory is data someone handed over: its sizes can ask for
gigabytes (`hidden_dim: 10**7`) and its weights can disagree with it. So the policy is first built on
the `meta` device (no memory), its parameter shapes are compared with the weights' shapes read from the
file's header, and only a payload that agrees is built for real. The strategy metadata must be a mapping,
a frozen encoder rebuilt from the config that differs from the one the weights were trained with is
warned about, and non-finite weights and normalizer statistics that would make every action NaN are
refused at load, not at the first step. A payload saved before env kinds declared their features names
the simulator's raw keys: they are read under their canonical names (`canonical_features`). `restore` is
the one path through all of it.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import nn

from vla.envs.features import canonical_name, renamed_features
from vla.policy import FlowPolicy, PolicyConfig
from vla.types import DataSpec
from vla.utils.config import build_dataclass
from vla.utils.limits import MAX_NORMALIZER_OFFSET, MAX_NORMALIZER_SCALE, MIN_NORMALIZER_SCALE

Shapes = Mapping[str, tuple[int, ...]]


class _WidthOnly(nn.Module):
    """Stands in for the frozen encoder while shapes are checked: the head needs only its width."""

    def __init__(self, out_dim: int) -> None:
        super().__init__()
        self.out_dim = out_dim


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 1


def parse_policy_config(payload: Any, source: str, error: type[Exception]) -> tuple[PolicyConfig, DataSpec]:
    """The policy config and data spec of a file's config, every bad value named with the file."""
    if not isinstance(payload, Mapping):
        raise error(f"{source}: the config is a {type(payload).__name__}, expected a JSON object (a mapping)")
    for key in ("policy", "spec"):
        if not isinstance(payload.get(key), Mapping):
            raise error(
                f"{source}: '{key}' is {type(payload.get(key)).__name__}, expected a mapping "
                "(a vla policy config has 'policy' and 'spec' entries)"
            )
    spec = payload["spec"]
    dims = spec.get("state_dims")
    if not isinstance(dims, Mapping) or not all(isinstance(k, str) and _whole(v) for k, v in dims.items()):
        raise error(f"{source}: spec.state_dims must map state keys to whole numbers >= 1, got {dims!r}")
    if not _whole(spec.get("action_dim")):
        raise error(f"{source}: spec.action_dim must be a whole number >= 1, got {spec.get('action_dim')!r}")
    unknown = sorted(set(spec) - {"state_dims", "action_dim"})
    if unknown:
        raise error(f"{source}: spec has unknown key(s) {unknown}; expected state_dims and action_dim")
    fields, dims = canonical_features(payload["policy"], dims)
    try:
        policy = build_dataclass(PolicyConfig, fields, "policy")  # types and unknown keys
        return policy, DataSpec(dims, spec["action_dim"])
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise error(f"{source}: 'policy' is not a valid policy config ({err})") from None


def canonical_features(policy: Mapping, dims: Mapping[str, int]) -> tuple[dict, dict[str, int]]:
    """A payload's policy fields and state dims under canonical feature names: a policy saved before
    features existed names the simulator's raw keys (`robot0_eef_pos`, an encoder's `agentview_image`), read
    now as `eef_pos` and `image.agentview`."""
    fields = renamed_features(policy, canonical_name)  # `agentview_image` -> `image.agentview`
    return fields, {canonical_name(k): v for k, v in dims.items()}


def expected_shapes(cfg: PolicyConfig, spec: DataSpec, vl_dim: int | None) -> dict[str, tuple[int, ...]]:
    """Every weight's shape the config implies, computed on the meta device (no memory allocated)."""
    with torch.device("meta"):
        stand_in = _WidthOnly(vl_dim) if cfg.encoder is not None and vl_dim is not None else None
        policy = FlowPolicy(cfg, spec, encoder=stand_in)
    return {k: tuple(v.shape) for k, v in policy.state_dict().items()}


def compare_shapes(expected: Shapes, found: Shapes, source: str, error: type[Exception]) -> None:
    missing = sorted(set(expected) - set(found))
    unexpected = sorted(set(found) - set(expected))
    if missing or unexpected:
        raise error(
            f"{source}: the weights do not match the config: missing {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}, unexpected {unexpected[:5]}{' ...' if len(unexpected) > 5 else ''}"
        )
    for key in sorted(expected):
        if tuple(found[key]) != tuple(expected[key]):
            raise error(
                f"{source}: weight {key!r} has shape {list(found[key])} but the config implies "
                f"{list(expected[key])}: the config disagrees with its weights (nothing was built)"
            )


def build_checked(payload: Mapping, shapes: Shapes, source: str, error: type[Exception]) -> FlowPolicy:
    """The policy `payload` describes, built only once its shapes agree with the file's `shapes`."""
    cfg, spec = parse_policy_config(payload, source, error)
    encoder = None
    saved = payload.get("encoder_spec")
    vl_dim = saved.get("out_dim") if isinstance(saved, Mapping) and _whole(saved.get("out_dim")) else None
    if cfg.encoder is not None and vl_dim is None:  # no saved width: the (frozen, file-less) encoder tells
        from vla.models.encoders import build_encoder

        encoder = build_encoder(cfg.encoder)
        vl_dim = encoder.out_dim
    compare_shapes(expected_shapes(cfg, spec, vl_dim), shapes, source, error)
    if cfg.encoder is not None and encoder is None:
        from vla.models.encoders import build_encoder

        encoder = build_encoder(cfg.encoder)
        if encoder.out_dim != vl_dim:
            raise error(
                f"{source}: the encoder built from the config gives {encoder.out_dim}-wide tokens, but the "
                f"weights were trained on {vl_dim}-wide ones (encoder_spec.out_dim)"
            )
    return FlowPolicy(cfg, spec, encoder=encoder)


def check_finite(policy: FlowPolicy, source: str, error: type[Exception]) -> None:
    """Refuse NaN/inf weights, and normalizer statistics outside the stated range (vla.utils.limits)."""
    for key, value in policy.state_dict().items():
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise error(f"{source}: weight {key!r} holds {bad} non-finite value(s) (NaN or inf)")
    for name in ("state_normalizer", "action_normalizer"):
        norm = getattr(policy, name)
        if not bool((norm.offset.abs() <= MAX_NORMALIZER_OFFSET).all()):
            raise error(
                f"{source}: {name}.offset holds values beyond +-{MAX_NORMALIZER_OFFSET:g} or not finite "
                f"(largest {norm.offset.abs().max().item():.3g}); expected the statistics of training data"
            )
        inside = (norm.scale >= MIN_NORMALIZER_SCALE) & (norm.scale <= MAX_NORMALIZER_SCALE)
        if not bool(inside.all()):
            bad = norm.scale[~inside]
            raise error(
                f"{source}: {name}.scale has {bad.numel()} entries outside [{MIN_NORMALIZER_SCALE:g}, "
                f"{MAX_NORMALIZER_SCALE:g}] (e.g. {bad[0].item():.3g}): zero or negative scales make "
                "normalized values infinite or flipped, huge ones send huge actions; expected the positive "
                "scales fitted on training data"
            )


def read_strategy_metadata(payload: Mapping, source: str, error: type[Exception]) -> dict:
    """The payload's strategy metadata (what strategies calibrated on the training data), or {}."""
    metadata = payload.get("strategy_metadata") or {}
    if not isinstance(metadata, Mapping):
        raise error(
            f"{source}: strategy_metadata must be a mapping (a JSON object), got "
            f"{type(metadata).__name__} {metadata!r:.80}"
        )
    return dict(metadata)


def warn_encoder_drift(policy: FlowPolicy, payload: Mapping, source: str) -> None:
    """Warn when the frozen encoder rebuilt from the config is not the one the weights were trained with
    (a local model folder changed since): its features may not match."""
    saved = payload.get("encoder_spec")
    if saved is None or policy.encoder is None:
        return
    now = json.loads(json.dumps(policy.encoder.spec(), default=str))
    if now != json.loads(json.dumps(saved, default=str)):
        warnings.warn(
            f"{source}: the frozen encoder rebuilt from the saved config differs from the one the weights "
            f"were trained with (spec {now} vs {saved}); its features may not match",
            stacklevel=4,
        )


def restore(
    payload: Mapping,
    shapes: Shapes,
    read_state: Callable[[], Mapping[str, torch.Tensor]],
    source: str,
    error: type[Exception],
    weights: str | None = None,
) -> FlowPolicy:
    """The eval-mode policy of a file: `payload` parsed and checked against the weights' `shapes` before
    anything is built, the weights (`read_state()`, only then) loaded strictly and checked finite, the
    strategy metadata set. `source` names the payload in errors, `weights` the weights (default: source)."""
    policy = build_checked(payload, shapes, source, error)
    metadata = read_strategy_metadata(payload, source, error)
    warn_encoder_drift(policy, payload, source)
    policy.load_state_dict(read_state(), strict=True)
    check_finite(policy, weights or source, error)
    policy.strategy_metadata = metadata
    return policy.eval()
