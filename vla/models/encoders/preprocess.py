"""Image preprocessing on tensors: uint8 [B, H, W, 3] (row 0 = top) -> normalized float [B, 3, h, w].

Each encoder takes its resize and normalization from its model (a transformers image processor, a
timm data config). The resize maps the whole frame onto the model's input size; no centre crop is
applied (robot frames are full views, and a crop would cut the gripper or the object off the edges).
Nothing is flipped: row 0 stays the top row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor
from torch.nn import functional as F

# PIL resampling enums as transformers image processors store them.
_PIL_RESAMPLE = {0: "nearest", 1: "bilinear", 2: "bilinear", 3: "bicubic", 4: "bilinear", 5: "bicubic"}


@dataclass(frozen=True)
class ImageTransform:
    size: tuple[int, int]  # (height, width)
    mean: tuple[float, float, float]
    std: tuple[float, float, float]
    interpolation: str = "bilinear"  # 'nearest' | 'bilinear' | 'bicubic'
    rescale: float = 1.0 / 255.0

    def __post_init__(self) -> None:
        if self.interpolation not in ("nearest", "bilinear", "bicubic"):
            raise ValueError(f"ImageTransform.interpolation {self.interpolation!r} is not supported")
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError(f"ImageTransform needs 3 means and 3 positive stds, got {self.mean}, {self.std}")

    def __call__(self, images: Tensor) -> Tensor:
        """uint8 [B, H, W, 3] -> float32 [B, 3, h, w], resized then normalized."""
        x = images.permute(0, 3, 1, 2).float()
        if tuple(x.shape[-2:]) != self.size:
            kwargs: dict[str, Any] = {"mode": self.interpolation}
            if self.interpolation != "nearest":
                kwargs.update(align_corners=False, antialias=True)
            x = F.interpolate(x, size=self.size, **kwargs).clamp_(0.0, 255.0)
        x = x * self.rescale
        mean = torch.tensor(self.mean, device=x.device).view(1, 3, 1, 1)
        std = torch.tensor(self.std, device=x.device).view(1, 3, 1, 1)
        return (x - mean) / std

    def spec(self) -> dict[str, Any]:
        return {
            "size": list(self.size),
            "mean": [round(float(v), 6) for v in self.mean],
            "std": [round(float(v), 6) for v in self.std],
            "interpolation": self.interpolation,
            "rescale": round(float(self.rescale), 9),
        }


def _three(values: Any, default: float) -> tuple[float, float, float]:
    if values is None:
        return (default,) * 3
    if isinstance(values, int | float):
        return (float(values),) * 3
    values = [float(v) for v in values]
    return tuple(values * 3)[:3] if len(values) == 1 else tuple(values[:3])  # type: ignore[return-value]


def _get(obj: Any, name: str, default: Any = None) -> Any:
    value = obj.get(name, default) if isinstance(obj, dict) else getattr(obj, name, default)
    return default if value is None else value


def hf_size(size: Any) -> tuple[int, int] | None:
    if size is None:
        return None
    if isinstance(size, int):
        return (size, size)
    height, width = _get(size, "height"), _get(size, "width")
    if height and width:
        return (int(height), int(width))
    edge = _get(size, "shortest_edge") or _get(size, "longest_edge")
    return (int(edge), int(edge)) if edge else None


def from_hf_image_processor(
    processor: Any, image_size: int | None = None, fallback_size: int | None = None
) -> ImageTransform:
    """Resize target, rescale and mean/std of a transformers image processor (SigLIP: 0.5/0.5;
    CLIP: OpenAI's mean/std). `image_size` overrides the processor's size."""
    if image_size is not None:
        size = (image_size, image_size)
    else:
        size = hf_size(_get(processor, "crop_size")) if _get(processor, "do_center_crop", False) else None
        size = size or hf_size(_get(processor, "size"))
        if size is None and fallback_size:
            size = (int(fallback_size), int(fallback_size))
        if size is None:
            raise ValueError(f"cannot tell the input size of image processor {type(processor).__name__}")
    normalize = _get(processor, "do_normalize", True)
    mean = _three(_get(processor, "image_mean"), 0.0) if normalize else (0.0, 0.0, 0.0)
    std = _three(_get(processor, "image_std"), 1.0) if normalize else (1.0, 1.0, 1.0)
    rescale = (
        float(_get(processor, "rescale_factor", 1 / 255)) if _get(processor, "do_rescale", True) else 1.0
    )
    resample = _get(processor, "resample", 2)
    interpolation = _PIL_RESAMPLE.get(int(resample), "bilinear") if isinstance(resample, int) else "bilinear"
    if isinstance(resample, str) or hasattr(resample, "value"):
        name = str(getattr(resample, "value", resample)).lower()
        interpolation = next((m for m in ("nearest", "bicubic", "bilinear") if m in name), "bilinear")
    return ImageTransform(size, mean, std, interpolation, rescale)


def from_timm_data_config(data_config: dict[str, Any], size: Sequence[int] | None = None) -> ImageTransform:
    """timm's `resolve_data_config` (input_size, mean, std, interpolation); crop_pct is not applied."""
    _, height, width = data_config["input_size"]
    if size is not None:
        height, width = int(size[0]), int(size[1])
    interpolation = data_config.get("interpolation", "bilinear")
    interpolation = interpolation if interpolation in ("nearest", "bilinear", "bicubic") else "bilinear"
    return ImageTransform(
        (int(height), int(width)),
        _three(data_config["mean"], 0.0),
        _three(data_config["std"], 1.0),
        interpolation,
    )
