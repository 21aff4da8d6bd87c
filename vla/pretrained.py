"""A policy as a pretrained directory, in the layout LeRobot policies use: what a robot stack or another
framework can read without Lightning, torch's pickle format or this package's classes.

    <dir>/config.json              the policy's config, its data spec, strategy metadata and format version
    <dir>/model.safetensors        its weights (normalizer buffers included; a frozen encoder is rebuilt from
                                   the config, as in a checkpoint)
    <dir>/normalizer.safetensors   the normalizer statistics alone (state/action offset and scale)

Loading parses JSON and safetensors only, never a pickle. The directory is written under a temporary
name and renamed, so a reader never sees half of one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import torch

from vla.policy import FlowPolicy

CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
STATS_FILE = "normalizer.safetensors"
FORMAT = "vla.pretrained/1"
NORMALIZERS = ("state_normalizer", "action_normalizer")


class PretrainedError(ValueError):
    """A pretrained directory that is missing a file or does not hold what its config says."""


def normalizer_stats(policy: FlowPolicy) -> dict[str, torch.Tensor]:
    return {
        f"{name}.{stat}": getattr(getattr(policy, name), stat).detach().cpu().contiguous()
        for name in NORMALIZERS
        for stat in ("offset", "scale")
    }


def save_pretrained(policy: FlowPolicy, directory: str | Path, extra: dict | None = None) -> Path:
    """Write `policy` to `directory` (replacing what is there only once the new one is complete)."""
    from safetensors.torch import save_file

    final = Path(directory)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        config = {
            "format": FORMAT,
            "type": "vla_flow_policy",
            **json.loads(json.dumps(policy.export_config(), default=str)),
            "strategy_metadata": dict(policy.strategy_metadata),
            **(
                {"encoder_spec": json.loads(json.dumps(policy.encoder.spec(), default=str))}
                if policy.encoder
                else {}
            ),
            **(extra or {}),
        }
        (tmp / CONFIG_FILE).write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
        state = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
        save_file(state, str(tmp / WEIGHTS_FILE), metadata={"format": FORMAT})
        save_file(normalizer_stats(policy), str(tmp / STATS_FILE), metadata={"format": FORMAT})
        if final.exists():
            old = final.with_name(f".{final.name}.old-{os.getpid()}")
            os.replace(final, old)
            os.replace(tmp, final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def is_pretrained_dir(path: str | Path) -> bool:
    return Path(path).is_dir() and (Path(path) / CONFIG_FILE).exists()


def from_pretrained(directory: str | Path, map_location: str | torch.device = "cpu") -> FlowPolicy:
    """Rebuild an eval-mode policy from a pretrained directory (no pickle anywhere)."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    d = Path(directory)
    for name in (CONFIG_FILE, WEIGHTS_FILE, STATS_FILE):
        if not (d / name).exists():
            raise PretrainedError(
                f"{d}: no {name}; a pretrained directory holds {CONFIG_FILE}, {WEIGHTS_FILE} and {STATS_FILE} "
                "(write one with vla.pretrained.save_pretrained or scripts/convert_checkpoint.py)"
            )
    try:
        config = json.loads((d / CONFIG_FILE).read_text())
    except json.JSONDecodeError as err:
        raise PretrainedError(f"{d / CONFIG_FILE}: not JSON ({err})") from None
    if config.get("format") != FORMAT:
        raise PretrainedError(f"{d / CONFIG_FILE}: format {config.get('format')!r}, expected {FORMAT!r}")
    try:
        policy = FlowPolicy.from_config(config)
    except (KeyError, TypeError, ValueError) as err:
        raise PretrainedError(f"{d / CONFIG_FILE}: not a policy config ({err})") from None
    try:
        state = load_file(str(d / WEIGHTS_FILE), device=str(map_location))
        stats = load_file(str(d / STATS_FILE), device=str(map_location))
    except (SafetensorError, OSError) as err:
        raise PretrainedError(f"{d}: unreadable safetensors ({err})") from None
    missing, unexpected = policy.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise PretrainedError(
            f"{d / WEIGHTS_FILE} does not match its config: missing {sorted(missing)[:5]}, "
            f"unexpected {sorted(unexpected)[:5]}"
        )
    for key, value in normalizer_stats(policy).items():
        if key not in stats or not torch.equal(stats[key].to(value.dtype), value):
            raise PretrainedError(f"{d / STATS_FILE}: {key} disagrees with the weights' normalizer")
    policy.strategy_metadata = dict(config.get("strategy_metadata") or {})
    return policy.eval()


def load_any(path: str | Path, map_location: str | torch.device = "cpu") -> FlowPolicy:
    """A pretrained directory or a Lightning checkpoint (read with weights_only=True)."""
    if is_pretrained_dir(path):
        return from_pretrained(path, map_location)
    from vla.checkpoint import load_policy

    return load_policy(path, map_location)
