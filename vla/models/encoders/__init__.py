"""Frozen vision-language encoders: images of several cameras + an instruction -> VL tokens.

    cfg = EncoderConfig(kind="tiny")                     # or hf / timm, see configs/model/encoder/
    encoder = build_encoder(cfg)
    out = encoder({"image.agentview": uint8 [B, H, W, 3], ...}, ["lift the cube"] * B)
    out.tokens [B, T, C], out.mask [B, T] (True = valid), out.source_ids [T]

transformers and timm are imported only when an encoder of that kind is built.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vla.models.encoders.base import (
    DEFAULT_CAMERAS,
    EncoderConfig,
    EncoderOutput,
    FrozenEncoder,
    concat_streams,
)
from vla.models.encoders.preprocess import ImageTransform
from vla.utils.config import build_dataclass

__all__ = [
    "DEFAULT_CAMERAS",
    "EncoderConfig",
    "EncoderOutput",
    "FrozenEncoder",
    "ImageTransform",
    "build_encoder",
    "concat_streams",
]


def build_encoder(cfg: EncoderConfig | Mapping[str, Any]) -> FrozenEncoder:
    """The frozen encoder an `EncoderConfig` (or a mapping of its fields) describes."""
    cfg = build_dataclass(EncoderConfig, cfg, "model.encoder")
    if cfg.kind == "tiny":
        from vla.models.encoders.tiny import TinyEncoder

        return TinyEncoder(cfg)
    if cfg.kind == "text":
        from vla.models.encoders.timm_text import TextOnlyEncoder

        return TextOnlyEncoder(cfg)
    if cfg.kind == "mobilenet":
        from vla.models.encoders.mobilenet import MobileNetTextEncoder

        return MobileNetTextEncoder(cfg)
    if cfg.kind == "hf":
        from vla.models.encoders.hf import HFEncoder

        return HFEncoder(cfg)
    from vla.models.encoders.timm_text import TimmTextEncoder

    return TimmTextEncoder(cfg)
