"""The old name of vla.persist.pretrained (pretrained directories and hub repos) and of
vla.persist.load_any, kept for callers and docs."""

from vla.persist.load import load_any
from vla.persist.pretrained import (
    CONFIG_FILE,
    FORMAT,
    HUB_ID,
    NORMALIZERS,
    STATS_FILE,
    WEIGHTS_FILE,
    PretrainedError,
    from_pretrained,
    is_hub_id,
    is_legacy_pretrained,
    is_pretrained_dir,
    normalizer_stats,
    read_config,
    resolve_pretrained,
    safetensors_shapes,
    save_pretrained,
)

__all__ = [
    "CONFIG_FILE",
    "FORMAT",
    "HUB_ID",
    "NORMALIZERS",
    "STATS_FILE",
    "WEIGHTS_FILE",
    "PretrainedError",
    "from_pretrained",
    "is_hub_id",
    "is_legacy_pretrained",
    "is_pretrained_dir",
    "load_any",
    "normalizer_stats",
    "read_config",
    "resolve_pretrained",
    "safetensors_shapes",
    "save_pretrained",
]
