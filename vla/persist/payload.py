"""What a policy's file says about it, written in one place for both formats: a Lightning checkpoint's
`vla` entry and a pretrained directory's config.json hold the same payload.

    {"policy": PolicyConfig fields, "spec": DataSpec fields, "strategy_metadata": {...},
     "encoder_spec": the frozen encoder's spec (only with an encoder)}

It is plain data (JSON types only), so `torch.load(weights_only=True)` and `json.loads` read it back alike,
and vla.persist.checks reads it back, checked, for every format.
"""

from __future__ import annotations

import json
from typing import Any

from vla.envs.features import raw_key, renamed_features
from vla.policy import FlowPolicy

CHECKPOINT_KEY = "vla"  # a Lightning checkpoint's entry that holds the payload
# what made the weights (vla.lit_module): datasets' fingerprints, training config and command, commit, and
# the checkpoint's own fingerprint. Beside CHECKPOINT_KEY, not in it: the fingerprint covers the weights and
# the policy's config only, so a retraining on another commit or machine can still match
PROVENANCE_KEY = "vla_provenance"


def plain(value: Any) -> Any:
    """`value` as JSON types: tuples become lists, paths and other objects their str."""
    return json.loads(json.dumps(value, default=str))


def policy_payload(policy: FlowPolicy) -> dict[str, Any]:
    """The payload of `policy`: its config and data spec, its strategy metadata and, to detect a changed
    local model folder at load time, its frozen encoder's spec."""
    payload = {**policy.export_config(), "strategy_metadata": dict(policy.strategy_metadata)}
    if policy.encoder is not None:
        payload["encoder_spec"] = policy.encoder.spec()
    return plain(payload)


def recorded_payload(payload: Any) -> Any:
    """`payload` with its features under their recorded names, the simulator's raw keys, as payloads were
    written before env kinds declared features: what a checkpoint's fingerprint hashes, so that a policy
    retrained now has the fingerprint (and evaluation key) of the same one trained before."""
    if not isinstance(payload, dict):
        return payload
    out = dict(payload)
    policy, spec = out.get("policy"), out.get("spec")
    if isinstance(policy, dict):
        out["policy"] = renamed_features(policy, raw_key)
    if isinstance(spec, dict) and isinstance(spec.get("state_dims"), dict):
        out["spec"] = {**spec, "state_dims": {raw_key(k): v for k, v in spec["state_dims"].items()}}
    return out
