"""Saving and loading a policy, both halves in one package (lerobot's `policies/pretrained.py` is the model):

    payload.py     what a file says about its policy: one writer for checkpoints and pretrained dirs
    checks.py      one set of checks for every format: types, shapes before memory, finite values,
                   encoder drift, strategy metadata (`restore`)
    checkpoint.py  Lightning .ckpt files, read as data (weights_only=True), fingerprinted and cited
    pretrained.py  pretrained directories and hub repos (config.json + safetensors)
    load.py        `load_any`, which every loader uses

Nothing loaded runs code: no pickle is read, and what a file says is checked before anything is built.
"""

from vla.persist.checkpoint import CheckpointError, load_policy, read_checkpoint
from vla.persist.load import can_load, load_any
from vla.persist.pretrained import PretrainedError, from_pretrained, save_pretrained

__all__ = [
    "CheckpointError",
    "PretrainedError",
    "can_load",
    "from_pretrained",
    "load_any",
    "load_policy",
    "read_checkpoint",
    "save_pretrained",
]
