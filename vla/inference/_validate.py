"""Shared input checks for the chunking kernels.

Every kernel rejects bad input with a ValueError that names the argument and the shape it got, so a
mis-wired rollout fails at the call site instead of producing a silently wrong chunk size or index.
"""

from __future__ import annotations

import math
import numbers

from torch import Tensor


def shape_str(x: Tensor) -> str:
    """Shape as a plain tuple, e.g. (2, 20, 16, 7), for error messages."""
    return str(tuple(x.shape))


def check_float_tensor(x: object, name: str, layout: str, ndim: int) -> Tensor:
    """A floating-point tensor of rank `ndim` with finite values; `layout` (e.g. "[B, N, H, D]") is
    quoted in the error so the caller sees what was expected."""
    if not isinstance(x, Tensor):
        raise TypeError(f"{name} must be a torch.Tensor {layout}, got {type(x).__name__}")
    if x.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D tensor {layout}, got shape {shape_str(x)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor {layout}, got dtype {x.dtype}")
    # NaN or inf would silently poison a log-determinant or an argmin. max(|x|) propagates NaN and is a
    # single cheap reduction (and, on GPU, a single sync), unlike an elementwise isfinite mask.
    if x.numel() and not math.isfinite(float(x.abs().amax())):
        raise ValueError(
            f"{name} must contain only finite values, got non-finite entries in shape {shape_str(x)}"
        )
    return x


def check_same_device(x: Tensor, name: str, ref: Tensor, ref_name: str) -> None:
    """Kernels follow their main input's device; a second input elsewhere is a caller bug."""
    if x.device != ref.device:
        raise ValueError(f"{name} is on {x.device} but {ref_name} is on {ref.device}")


def check_finite_number(value: float, name: str) -> float:
    """A real, finite Python/NumPy scalar (bool excluded: True as a weight is a bug)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def check_int(value: int, name: str, minimum: int) -> int:
    """An int >= minimum (bool excluded)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)
