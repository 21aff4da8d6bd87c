"""GR00T-style image augmentation for on-the-fly encoding: random crop (95%), resize back, colour jitter.

Only possible when frames are encoded on the fly: cached features are of the unaugmented frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torchvision.transforms import v2


@dataclass
class AugmentConfig:
    crop_scale: float = 0.95
    brightness: float = 0.3
    contrast: float = 0.4
    saturation: float = 0.5
    hue: float = 0.08

    def __post_init__(self) -> None:
        if not 0.0 < self.crop_scale <= 1.0:
            raise ValueError(f"data.augment.crop_scale must be in (0, 1], got {self.crop_scale}")
        if not 0.0 <= self.hue <= 0.5:
            raise ValueError(f"data.augment.hue must be in [0, 0.5], got {self.hue}")
        for name in ("brightness", "contrast", "saturation"):
            if getattr(self, name) < 0:
                raise ValueError(f"data.augment.{name} must be >= 0, got {getattr(self, name)}")


class ImageAugment:
    def __init__(self, cfg: AugmentConfig) -> None:
        self.cfg = cfg
        self.jitter = v2.ColorJitter(cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue)

    def __call__(self, image: Tensor) -> Tensor:
        """uint8 [H, W, 3] (top row first) -> the same shape and dtype, augmented."""
        h, w = image.shape[:2]
        chw = image.permute(2, 0, 1)
        ch, cw = max(1, round(h * self.cfg.crop_scale)), max(1, round(w * self.cfg.crop_scale))
        top = int(torch.randint(0, h - ch + 1, ()))
        left = int(torch.randint(0, w - cw + 1, ()))
        chw = v2.functional.resized_crop(chw, top, left, ch, cw, [h, w], antialias=True)
        return self.jitter(chw).permute(1, 2, 0).contiguous()
