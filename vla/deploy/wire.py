"""openpi's wire format: msgpack, with NumPy arrays as maps {__ndarray__, data, dtype, shape} and NumPy
scalars as {__npgeneric__, data, dtype}, so `openpi_client.WebsocketClientPolicy` talks to our server
unchanged. Only plain numeric dtypes cross the wire: never objects, and never a pickle."""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

NUMERIC_KINDS = "biuf"  # bool, signed and unsigned integers, floats


class WireError(ValueError):
    """A frame that is not a msgpack-numpy message this server accepts."""


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray | np.generic) and obj.dtype.kind not in NUMERIC_KINDS:
        raise WireError(f"cannot send an array of dtype {obj.dtype} (numeric dtypes only)")
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot pack {type(obj).__name__}")


def _decode(obj: dict) -> Any:
    if b"__ndarray__" in obj or b"__npgeneric__" in obj:
        try:
            dtype = np.dtype(obj[b"dtype"])
        except (KeyError, TypeError) as err:
            raise WireError(f"an array without a valid dtype ({err})") from None
        if dtype.kind not in NUMERIC_KINDS:
            raise WireError(f"arrays of dtype {dtype} are refused (numeric dtypes only)")
        if b"__npgeneric__" in obj:
            return dtype.type(obj[b"data"])
        try:
            shape = tuple(int(s) for s in obj[b"shape"])
            return np.frombuffer(obj[b"data"], dtype=dtype).reshape(shape).copy()
        except (KeyError, TypeError, ValueError) as err:
            raise WireError(f"an array whose data does not fit its shape and dtype ({err})") from None
    return obj


def packb(obj: Any) -> bytes:
    return msgpack.packb(obj, default=_encode)


def unpackb(data: bytes) -> Any:
    """Decode one frame; anything that is not msgpack (or holds a non-numeric array) is a WireError."""
    try:
        return msgpack.unpackb(data, object_hook=_decode, strict_map_key=False)
    except WireError:
        raise
    except Exception as err:  # msgpack raises several unrelated types on garbage
        raise WireError(f"not a msgpack message ({type(err).__name__}: {err})") from None
