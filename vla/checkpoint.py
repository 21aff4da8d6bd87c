"""The old name of vla.persist.checkpoint (Lightning checkpoints read as data), kept for callers and docs."""

from vla.persist.checkpoint import (
    CHECKPOINT_KEY,
    PROVENANCE_KEY,
    CheckpointError,
    checkpoint_fingerprint,
    cite_checkpoint,
    load_policy,
    policy_fingerprint,
    policy_state,
    read_checkpoint,
    write_entries,
)

__all__ = [
    "CHECKPOINT_KEY",
    "PROVENANCE_KEY",
    "CheckpointError",
    "checkpoint_fingerprint",
    "cite_checkpoint",
    "load_policy",
    "policy_fingerprint",
    "policy_state",
    "read_checkpoint",
    "write_entries",
]
