"""Lightning checkpoints: their vla entries written, read without running code, and a policy rebuilt from
one (torch only).

A checkpoint is data: tensors, numbers, strings and containers of them. It is read with
`torch.load(weights_only=True)`, whose unpickler refuses every other object, so a crafted file that
would construct an arbitrary Python object (and run code while doing so) is rejected before anything
in it runs. vla's own checkpoints (Lightning's `.ckpt` files with a `vla` entry) hold nothing else.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import torch

from vla.persist.checks import restore
from vla.persist.payload import CHECKPOINT_KEY, PROVENANCE_KEY, policy_payload, recorded_payload
from vla.policy import FlowPolicy
from vla.utils.io import content_fingerprint


class CheckpointError(ValueError):
    """A file that is not a vla checkpoint, or one that holds more than data."""


def policy_fingerprint(path: str | Path) -> str:
    """What an evaluation of `path` depends on: a vla `.ckpt`'s weights and its vla entry (not the
    optimizer state or the paths Lightning records, which differ between clones), a pretrained
    directory's files, any other file's bytes. Equal for a deterministic retraining anywhere."""
    path = Path(path)
    if not (path.is_file() and path.suffix == ".ckpt"):
        return content_fingerprint(path)
    try:
        ckpt = read_checkpoint(path)
    except CheckpointError:
        return content_fingerprint(path)
    return checkpoint_fingerprint(ckpt)


def checkpoint_fingerprint(ckpt: dict[str, Any]) -> str:
    """`policy_fingerprint` of a checkpoint's contents (in memory, as Lightning is about to save them, or
    as read): its state_dict's tensors by name, dtype and shape, and its vla entry (its features under
    their raw keys, `recorded_payload`: as entries were written before features)."""
    digest = hashlib.sha256()
    for key in sorted(ckpt["state_dict"]):
        tensor = ckpt["state_dict"][key].detach().cpu().contiguous()
        digest.update(f"{key}\0{tensor.dtype}\0{tuple(tensor.shape)}\0".encode())
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().tobytes())
    digest.update(json.dumps(recorded_payload(ckpt[CHECKPOINT_KEY]), sort_keys=True, default=str).encode())
    return digest.hexdigest()


def write_entries(checkpoint: dict[str, Any], policy: FlowPolicy, provenance: dict | None = None) -> None:
    """Add vla's entries to a checkpoint Lightning is about to save: the policy's payload and, when the run
    recorded one, what made it, with the fingerprint of exactly what is being saved."""
    checkpoint[CHECKPOINT_KEY] = policy_payload(policy)
    if provenance is not None:
        checkpoint[PROVENANCE_KEY] = {**provenance, "fingerprint": checkpoint_fingerprint(checkpoint)}


def cite_checkpoint(path: str | Path) -> dict[str, Any]:
    """What a record of an evaluation cites of its checkpoint: its fingerprint and, for a vla checkpoint
    that records them, the fingerprints it was made from (datasets, code, training command), not the
    full training config; {"fingerprint"} alone for other files or older checkpoints."""
    path = Path(path)
    try:
        ckpt = read_checkpoint(path) if path.is_file() and path.suffix == ".ckpt" else None
    except CheckpointError:
        ckpt = None
    if ckpt is None:
        return {"fingerprint": policy_fingerprint(path)}
    record = ckpt.get(PROVENANCE_KEY)
    cited = {"fingerprint": checkpoint_fingerprint(ckpt)}
    if isinstance(record, dict):
        training = record.get("training") or {}
        cited["made_from"] = {
            "datasets": [
                {k: d.get(k) for k in ("task", "name", "fingerprint", "content", "demos_used")}
                for d in record.get("datasets") or []
                if isinstance(d, dict)
            ],
            "code": record.get("code"),
            "command": training.get("command"),
            "config": training.get("config_digest"),
        }
    return cited


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """The checkpoint's contents as plain data; refuses files that hold code or are not checkpoints."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    if not path.is_file():
        raise CheckpointError(
            f"{path} is a directory without a config.json: neither a checkpoint file nor a pretrained directory"
        )
    archive = zipfile.is_zipfile(path)
    with open(path, "rb") as f:
        head = f.read(2)
    if not archive and not (len(head) == 2 and head[0] == 0x80 and head[1] <= 5):  # legacy: a pickle
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint: it is neither the zip archive torch.save writes nor a "
            f"legacy pickle (it starts with bytes {head.hex() or 'none: the file is empty'}); expected a "
            "file written by torch.save, e.g. a training run's checkpoints/last.ckpt"
        )
    try:  # mmap: a large file's tensors are read lazily, so shapes are checked before memory is spent
        ckpt = torch.load(path, map_location=map_location, weights_only=True, mmap=archive)
    except pickle.UnpicklingError as err:
        reason = str(err).strip().splitlines()
        if any("weights only" in line.lower() or "weights_only" in line for line in reason):
            found = re.search(r"GLOBAL ([\w.]+)", str(err))
            what = f"it references {found.group(1)}" if found else "it holds objects that are not data"
            raise CheckpointError(
                f"refusing to load {path}: {what}, and a checkpoint may hold only tensors and plain data. "
                f"vla reads checkpoints with weights_only=True and never runs code from a file; nothing in "
                f"it was executed"
            ) from None
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint ({reason[0] if reason else type(err).__name__})"
        ) from None
    except Exception as err:  # not a torch file: garbage trips the unpickler anywhere (KeyError, EOF, zip)
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        raise CheckpointError(
            f"{path} is not a readable torch checkpoint ({type(err).__name__}{': ' + first if first else ''}); "
            f"expected a file written by torch.save, e.g. a training run's checkpoints/last.ckpt"
        ) from None
    if not isinstance(ckpt, dict) or CHECKPOINT_KEY not in ckpt or "state_dict" not in ckpt:
        raise CheckpointError(
            f"{path} is not a vla checkpoint (expected a dict with '{CHECKPOINT_KEY}' and 'state_dict' entries)"
        )
    return ckpt


def policy_state(ckpt: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The policy's weights: the EMA copy when the run kept one (that is what rollouts used)."""
    state_dict = ckpt["state_dict"]
    prefix = "ema.module." if any(k.startswith("ema.module.") for k in state_dict) else "policy."
    return {k[len(prefix) :]: v for k, v in state_dict.items() if k.startswith(prefix)}


def load_policy(ckpt_path: str | Path, map_location: str | torch.device = "cpu") -> FlowPolicy:
    """Rebuild a ready (eval-mode) policy, normalizers included, from a checkpoint, checked as every format
    is (vla.persist.checks.restore: shapes before memory, finite weights, encoder drift, metadata)."""
    ckpt = read_checkpoint(ckpt_path, map_location)
    if not isinstance(ckpt["state_dict"], dict) or not all(
        isinstance(v, torch.Tensor) for v in ckpt["state_dict"].values()
    ):
        raise CheckpointError(f"{ckpt_path}: 'state_dict' must map names to tensors")
    state = policy_state(ckpt)
    legacy = state.pop("aac_alpha", None)  # checkpoints from before strategy_metadata kept it as a buffer
    shapes = {k: tuple(v.shape) for k, v in state.items()}
    where = f"{ckpt_path} ['{CHECKPOINT_KEY}']"
    policy = restore(ckpt[CHECKPOINT_KEY], shapes, lambda: state, where, CheckpointError, str(ckpt_path))
    metadata = policy.strategy_metadata
    if legacy is not None and "aac_alpha" not in metadata and legacy.numel() == 1 and torch.isfinite(legacy):
        metadata["aac_alpha"] = float(legacy)
    return policy
