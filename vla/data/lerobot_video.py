"""Camera frames of a LeRobotDataset v3.0: mp4 written as LeRobot writes it, and read back one episode
at a time (a seek to its span, each stream checked against info.json before a frame is kept); `image`
cameras' PNG or JPEG cells decoded with their size checked first."""

from __future__ import annotations

import io
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vla.data.hdf5 import DatasetError
from vla.data.lerobot_format import MAX_INDEX, is_count, template_path

if TYPE_CHECKING:
    import pyarrow as pa

VIDEO_PIX_FMT, VIDEO_GOP = "yuv420p", 2  # LeRobot's encoding defaults


# --- writing ----------------------------------------------------------------------------------------
def write_video(path: Path, frames: np.ndarray, fps: int) -> None:
    """`frames` (uint8 [T, H, W, 3]) as an H.264 mp4 at `path`, whose folder this creates."""
    import imageio.v2 as imageio

    path.parent.mkdir(parents=True)
    # as LeRobot writes video: yuv420p (browsers play it) and a keyframe every GOP frames (random
    # access decodes at most GOP - 1 frames before the one asked for)
    with imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        quality=9,
        macro_block_size=1,
        pixelformat=VIDEO_PIX_FMT,
        ffmpeg_params=["-g", str(VIDEO_GOP)],
    ) as w:
        for f in frames:
            w.append_data(f)


def video_feature(frames: np.ndarray, fps: int) -> dict:
    """info.json's feature of a video camera: its frame shape and how write_video encoded it."""
    h, w, c = frames.shape[1:]
    return {
        "dtype": "video",
        "shape": [h, w, c],
        "names": ["height", "width", "channels"],
        "info": {
            "video.fps": fps,
            "video.codec": "h264",
            "video.pix_fmt": VIDEO_PIX_FMT,
            "video.g": VIDEO_GOP,
            "video.height": h,
            "video.width": w,
        },
    }


# --- reading: shapes, image cells ---------------------------------------------------------------------
def frame_shape(feature: dict, cam: str, where: str) -> tuple[int, int]:
    """A camera's (height, width) from info.json: shape [H, W, 3], or in the order its names give."""
    shape, names = feature.get("shape"), feature.get("names")
    if not (isinstance(shape, list) and len(shape) == 3 and all(is_count(s) for s in shape)):
        raise DatasetError(f"{where}: {cam} shape is {shape!r}, expected [height, width, 3]")
    axes = [str(n).lower().removesuffix("s") for n in names] if isinstance(names, list) else []
    if len(axes) == 3 and {"height", "width", "channel"} == set(axes):
        h, w, c = (shape[axes.index(a)] for a in ("height", "width", "channel"))
    else:
        h, w, c = shape
    if c != 3:
        raise DatasetError(f"{where}: {cam} has {c} channels; only RGB (3) cameras are imported")
    return h, w


def _decode(cell: Any, cam: str, hw: tuple[int, int], where: str) -> np.ndarray:
    """An `image` feature's cell ({bytes, path}, PNG or JPEG) as uint8 [H, W, 3], its size checked from
    the header before a pixel is decoded."""
    from PIL import Image

    if not isinstance(cell, dict) or not isinstance(cell.get("bytes"), bytes):
        raise DatasetError(f"{where} holds {type(cell).__name__}, expected image bytes")
    try:
        image = Image.open(io.BytesIO(cell["bytes"]))
        size = (image.height, image.width)
        pixels = np.asarray(image.convert("RGB")) if size == hw else None
    except (OSError, Image.DecompressionBombError) as err:  # UnidentifiedImageError is an OSError
        raise DatasetError(f"{where} holds bytes that are no image ({err})") from None
    if pixels is None:
        raise DatasetError(f"{where} is {size[0]}x{size[1]}, info.json says {hw[0]}x{hw[1]}")
    return pixels


def image_frames(cells: pa.Array, lo: int, hi: int, cam: str, hw: tuple[int, int], data: Path) -> np.ndarray:
    """An `image` camera's frames of data rows [lo, hi) (in `index` order), each checked as it decodes."""
    out = np.empty((hi - lo, *hw, 3), np.uint8)
    for i, cell in enumerate(cells[lo:hi].to_pylist()):
        out[i] = _decode(cell, cam, hw, f"{data}: {cam!r} row {lo + i}")
    return out


# --- reading: an episode's span of a video ------------------------------------------------------------
def video_fps(feature: dict, cam: str, fps: float, where: str) -> None:
    """A video's `video.fps` (when given) must be the dataset's: its timestamps are read at that rate."""
    given = (feature.get("info") or {}).get("video.fps", fps)
    if isinstance(given, bool) or not isinstance(given, (int, float)) or abs(given - fps) > 1e-6:
        raise DatasetError(f"{where}: {cam} 'video.fps' is {given!r}, expected the dataset's fps {fps}")


def _video_index(row: dict, cam: str, field: str) -> int:
    value = row.get(f"videos/{cam}/{field}", 0)
    if not (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= MAX_INDEX):
        raise DatasetError(
            f"{row['where']}: 'videos/{cam}/{field}' is {value!r}, expected an integer in [0, {MAX_INDEX}]"
        )
    return value


def _timestamp(row: dict, cam: str, field: str, default: float | None = None) -> float:
    value = row.get(f"videos/{cam}/{field}", default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
        raise DatasetError(
            f"{row['where']}: 'videos/{cam}/{field}' is {value!r}, expected a finite time >= 0 in seconds"
        )
    return float(value)


def video_span(row: dict, cam: str, rows: int, fps: float) -> float:
    """The episode's start in its video; [from_timestamp, to_timestamp) must hold one frame a row."""
    start = _timestamp(row, cam, "from_timestamp")
    end = _timestamp(row, cam, "to_timestamp", start + rows / fps)
    if round((end - start) * fps) != rows:
        raise DatasetError(
            f"{row['where']}: {cam} [{start}, {end}) spans {round((end - start) * fps)} frames at {fps:g} "
            f"fps, but the episode has {rows} rows"
        )
    return start


@dataclass(frozen=True)
class VideoSpan:
    """One episode's part of a camera's video: `rows` frames from `start` seconds, each `hw` in size.
    `where`: the episode's row, for errors."""

    path: Path
    cam: str
    start: float
    rows: int
    hw: tuple[int, int]
    fps: float
    where: str


def _open_video(span: VideoSpan) -> Iterator[Any]:
    """An ffmpeg reader of the span's frames from its start (seeking half a frame early, so that the frame
    at `start` is the first kept), every decoded frame passed through (none dropped or repeated)."""
    import imageio_ffmpeg

    early = span.start - 0.5 / span.fps
    return imageio_ffmpeg.read_frames(
        span.path,
        input_params=["-ss", f"{early:.6f}"] if early > 0 else [],
        output_params=["-fps_mode", "passthrough", "-frames:v", str(span.rows)],
    )


def _check_stream(meta: dict, span: VideoSpan) -> None:
    """The stream's size, rate and length against info.json and the episode, before a frame is kept."""
    (w, h), (want_h, want_w) = meta["size"], span.hw
    if (h, w) != span.hw:
        raise DatasetError(
            f"{span.path}: frames are {h}x{w}, info.json's {span.cam} shape says {want_h}x{want_w}"
        )
    if meta.get("fps") and abs(meta["fps"] - span.fps) > 0.01:
        raise DatasetError(f"{span.path}: the video runs at {meta['fps']} fps, the dataset at {span.fps:g}")
    if meta.get("duration") and span.start >= meta["duration"]:
        raise DatasetError(
            f"{span.where}: 'videos/{span.cam}/from_timestamp' {span.start} is past the end of {span.path} "
            f"({meta['duration']} s)"
        )


def video_frames(span: VideoSpan) -> np.ndarray:
    """The span's frames, uint8 [rows, H, W, 3]; only those are decoded and kept."""
    out = np.empty((span.rows, *span.hw, 3), np.uint8)
    reader = _open_video(span)
    kept = 0
    try:
        _check_stream(next(reader), span)
        for kept, raw in enumerate(reader, 1):
            out[kept - 1] = np.frombuffer(raw, np.uint8).reshape(*span.hw, 3)
    except (OSError, RuntimeError, StopIteration) as err:
        raise DatasetError(f"{span.path}: not a readable video ({str(err)[:500]})") from None
    finally:
        reader.close()
    if kept != span.rows:
        raise DatasetError(
            f"{span.where}: {span.path} holds {kept} frames from 'videos/{span.cam}/from_timestamp' "
            f"{span.start}, the episode has {span.rows} rows"
        )
    return out


def episode_video(root: Path, info: dict, row: dict, cam: str, rows: int) -> np.ndarray:
    """One episode's frames of a `video` camera, from the file its row names."""
    where = row["where"]
    fps = info["fps"]
    video_fps(info["features"][cam], cam, fps, str(root / "meta" / "info.json"))
    start = video_span(row, cam, rows, fps)
    chunk, file = _video_index(row, cam, "chunk_index"), _video_index(row, cam, "file_index")
    path = template_path(
        root, info.get("video_path"), where, video_key=cam, chunk_index=chunk, file_index=file
    )
    if not path.is_file():
        raise DatasetError(
            f"{where}: no video file {path} (videos/{cam}/chunk_index {chunk}, videos/{cam}/file_index {file})"
        )
    hw = frame_shape(info["features"][cam], cam, str(root / "meta" / "info.json"))
    return video_frames(VideoSpan(path, cam, start, rows, hw, fps, where))
