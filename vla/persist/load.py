"""One way in for every loader (evaluate, serve, the benchmarks, the entropy probe, BID's weak policy,
convert_checkpoint): a policy from a Lightning checkpoint, a pretrained directory or a hub repo id."""

from __future__ import annotations

from pathlib import Path

import torch

from vla.persist.checkpoint import load_policy
from vla.persist.pretrained import from_pretrained, is_hub_id, is_pretrained_dir
from vla.policy import FlowPolicy


def load_any(source: str | Path, map_location: str | torch.device = "cpu") -> FlowPolicy:
    """The eval-mode policy `source` names: a pretrained directory or hub repo id (`user/repo`, safetensors
    only), or a vla `.ckpt` (read with weights_only=True); every format checked the same way."""
    if is_pretrained_dir(source) or is_hub_id(source):
        return from_pretrained(source, map_location)
    return load_policy(source, map_location)


def can_load(source: str | Path | None) -> bool:
    """Whether `source` names something `load_any` would read now: a local file or directory that exists,
    or a hub repo id. A checkpoint that is not written yet (BID's weak.ckpt early in training) is not."""
    return bool(source) and (Path(source).exists() or is_hub_id(source))
