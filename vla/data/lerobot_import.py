"""LeRobotDataset v3.0 folders into our episodes, read so that nothing is misread without an error.

- Every episode's rows come from its `dataset_from_index..dataset_to_index` range, which must be in order,
  inside the data and not overlapping; every camera's frames from that episode's own
  `videos/<key>/chunk_index` / `file_index` file, decoded from its `from_timestamp` to its `to_timestamp`
  only (a seek, not the whole file), one frame per row, each frame the shape info.json gives.
- `fps` is read and must be the one asked for (our control rate): resampling would change the actions'
  meaning, so a dataset at another rate is refused, never trained on at the wrong rate; every video's
  `video.fps` and its stream's rate must be that same rate.
- File paths come from info.json's templates with the documented fields only (`{video_key}`,
  `{chunk_index}`, `{file_index}`, integer format specs of at most MAX_FORMAT_WIDTH digits, indices >= 0)
  and must resolve inside the dataset folder; no file is read through a link that leaves it.
- Columns are read as arrays (never Python lists); each numeric feature's width must be the one info.json
  declares, rows may not be ragged or null, and float values must be finite.
- State names as LeRobot writes them: a list, a dict of lists, or dotted `<key>.<i>` names; their count
  must equal the state's width. `image` cameras (PNG bytes in the parquet) and `video` cameras both load.
- Each error names the file and the field.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import string
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vla.data.hdf5 import DatasetError, Episode
from vla.data.lerobot import IMAGE_SUFFIX, SIM_STATE

if TYPE_CHECKING:
    import pyarrow as pa

TEMPLATE_FIELDS = {"video_key", "chunk_index", "file_index"}
MAX_FORMAT_WIDTH = 6  # digits of a path template's `{file_index:0Nd}` (LeRobot writes 03d): no 300 MB names
MAX_INDEX = 10**MAX_FORMAT_WIDTH - 1  # a chunk or file index that such a width can write
MAX_EPISODE_FRAMES = 36_000  # frames decoded per episode and camera: 30 minutes at 20 Hz
FORMAT_SPEC = re.compile(r"0?(\d*)d?")
NUMERIC = (
    "observation.state",
    "action",
    SIM_STATE,
    "observation.sim_state",
    "next.reward",
    "next.done",
    "index",
)
REQUIRED = ("observation.state", "action", "index")


def is_lerobot_dir(path: str | Path) -> bool:
    return (Path(path) / "meta" / "info.json").exists()


def _need(mapping: dict, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in mapping:
        raise DatasetError(f"{where}: no {key!r} field")
    value = mapping[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise DatasetError(f"{where}: {key!r} is {value!r}, expected {getattr(kind, '__name__', kind)}")
    return value


def inside(root: Path, path: Path) -> Path:
    """`path` resolved, refused when it (or a link on the way) leads outside the dataset folder: a
    dataset names only its own files."""
    resolved = path.resolve()
    if not resolved.is_relative_to(root.resolve()):
        raise DatasetError(f"{path}: a link to {resolved}, outside the dataset folder {root}; not read")
    return resolved


def read_info(root: str | Path) -> dict:
    root = Path(root)
    path = root / "meta" / "info.json"
    if not path.exists():
        raise DatasetError(f"{root}: no meta/info.json, not a LeRobotDataset folder")
    try:
        info = json.loads(inside(root, path).read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetError(f"{path}: not JSON ({err})") from None
    if not isinstance(info, dict):
        raise DatasetError(f"{path}: holds a JSON {type(info).__name__}, expected an object")
    if not str(info.get("codebase_version", "")).startswith("v3"):
        raise DatasetError(f"{path}: codebase_version {info.get('codebase_version')!r}, expected v3.x")
    features = _need(info, "features", str(path), dict)
    for key in ("observation.state", "action"):
        if key not in features:
            raise DatasetError(f"{path}: features has no {key!r} (it has {sorted(features)})")
    for key, feature in features.items():
        if not isinstance(feature, dict):
            raise DatasetError(f"{path}: features[{key!r}] is {feature!r}, expected an object")
    fps = _need(info, "fps", str(path), (int, float))
    if not fps > 0 or not math.isfinite(fps):
        raise DatasetError(f"{path}: fps is {fps}, expected a positive rate")
    return info


def _check_spec(template: str, spec: str, where: str) -> None:
    """An integer format spec (`03d`, `d`) whose width has at most MAX_FORMAT_WIDTH digits."""
    match = FORMAT_SPEC.fullmatch(spec)
    if not match:
        raise DatasetError(f"{where}: template {template!r} has format spec {spec!r}; only e.g. 03d")
    digits = match.group(1)
    if len(digits) > 2 or int(digits or 0) > MAX_FORMAT_WIDTH:
        raise DatasetError(
            f"{where}: template {template!r} has format spec {spec!r}; widths are at most "
            f"{MAX_FORMAT_WIDTH} digits"
        )


def template_path(root: Path, template: Any, where: str, **fields: Any) -> Path:
    """`template` filled with the documented fields only, resolved inside `root` (else refused)."""
    if not isinstance(template, str) or not template:
        raise DatasetError(f"{where}: expected a path template string, got {template!r}")
    for _, name, spec, conversion in string.Formatter().parse(template):
        if name is None:
            continue
        if name not in TEMPLATE_FIELDS or conversion is not None:
            raise DatasetError(
                f"{where}: template {template!r} uses {{{name}}}; only {sorted(TEMPLATE_FIELDS)}"
            )
        if spec:
            _check_spec(template, spec, where)
    path = (root / template.format(**fields)).resolve()
    if not path.is_relative_to(root.resolve()):
        raise DatasetError(f"{where}: {template!r} resolves to {path}, outside the dataset folder {root}")
    return path


def state_names(feature: dict, where: str) -> list[str]:
    """The state's names as one list, from any layout LeRobot writes."""
    names = feature.get("names")
    if isinstance(names, dict):
        lists = [v for v in names.values() if isinstance(v, list)]
        if len(lists) != 1:
            raise DatasetError(f"{where}: observation.state names {names!r}: expected one list of names")
        names = lists[0]
    if names is None:
        return []
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise DatasetError(f"{where}: observation.state names must be a list of strings, got {names!r}")
    return names


def state_splits(
    names: list[str], width: int, keys: list[str] | None, where: str
) -> dict[str, tuple[int, int]]:
    """Column ranges of each state key from dotted names `<key>.<i>` (contiguous, in order); one `state`
    key when the names say nothing. Names must count the state's columns."""
    if names and len(names) != width:
        raise DatasetError(f"{where}: observation.state has {width} columns but {len(names)} names")
    if not names or not all("." in n and n.rsplit(".", 1)[1].isdigit() for n in names):
        return {"state": (0, width)}
    spans: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        spans.setdefault(name.rsplit(".", 1)[0], []).append(i)
    for key, cols in spans.items():
        if cols != list(range(cols[0], cols[0] + len(cols))):
            raise DatasetError(f"{where}: the columns of state key {key!r} are not contiguous: {cols}")
    if keys and list(spans) != list(keys):
        raise DatasetError(f"{where}: observation.state names give keys {list(spans)}, vla.state_keys {keys}")
    return {k: (v[0], v[-1] + 1) for k, v in spans.items()}


# --- parquet files, read as arrays ----------------------------------------------------------------
def parquet_files(root: Path, folder: str) -> list[Path]:
    """`<folder>/chunk-*/file-*.parquet`, each inside the dataset folder."""
    files = sorted((root / folder).glob("chunk-*/file-*.parquet"))
    for f in files:
        inside(root, f)
    return files


def read_parquet(path: Path, wanted: list[str]) -> pa.Table:
    """The columns of `wanted` that `path` has (the others are not read at all)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        names = pq.read_schema(path).names
        return pq.read_table(path, columns=[c for c in wanted if c in names])
    except (pa.ArrowException, OSError) as err:
        raise DatasetError(f"{path}: not a readable parquet file ({err})") from None


def _values(column: pa.Array, name: str, where: str) -> tuple[pa.Array, int]:
    """A list column's flat values and its width (rows of one length); a scalar column as width 1."""
    import pyarrow as pa
    import pyarrow.compute as pc

    kind = column.type
    if pa.types.is_fixed_size_list(kind):
        return column.flatten(), kind.list_size
    if not (pa.types.is_list(kind) or pa.types.is_large_list(kind)):
        return column, 1
    lengths = pc.list_value_length(column).to_numpy(zero_copy_only=False)
    ragged = np.flatnonzero(lengths != lengths[0]) if len(lengths) else []
    if len(ragged):
        row = int(ragged[0])
        raise DatasetError(f"{where}: {name!r} row {row} has {lengths[row]} values, row 0 has {lengths[0]}")
    return column.flatten(), int(lengths[0]) if len(lengths) else 0


def numeric_column(table: pa.Table, name: str, where: str) -> np.ndarray:
    """A numeric feature as a [rows, width] array straight from arrow: no nulls, no ragged rows, numbers
    only, floats finite."""
    import pyarrow as pa

    column = table.column(name).combine_chunks()
    if column.null_count:
        raise DatasetError(f"{where}: {name!r} has {column.null_count} empty (null) rows")
    values, width = _values(column, name, where)
    kind = values.type
    if not (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind)):
        raise DatasetError(f"{where}: {name!r} holds {kind}, expected numbers")
    if values.null_count:
        raise DatasetError(f"{where}: {name!r} has {values.null_count} empty (null) values")
    array = values.to_numpy(zero_copy_only=False).reshape(len(column), width)
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        row, col = (int(i[0]) for i in np.nonzero(~np.isfinite(array)))
        raise DatasetError(f"{where}: {name!r} row {row} holds {array[row, col]}; expected finite numbers")
    return array


def declared_width(features: dict, name: str, where: str) -> int:
    """The width info.json declares for a 1-D feature (a scalar's shape is [1] or [])."""
    shape = features[name].get("shape")
    if shape is None and name not in ("observation.state", "action"):
        return 1
    if not (isinstance(shape, list) and len(shape) <= 1 and all(_count(s) for s in shape)):
        raise DatasetError(f"{where}: features[{name!r}] shape is {shape!r}, expected [width]")
    return shape[0] if shape else 1


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def _check_width(array: np.ndarray, name: str, features: dict, path: Path, where: str) -> None:
    if name not in features:
        raise DatasetError(f"{path}: column {name!r} is not declared in info.json's features ({where})")
    width = declared_width(features, name, where)
    if array.shape[1] != width:
        raise DatasetError(f"{path}: {name!r} has {array.shape[1]} columns, info.json says [{width}]")


def file_columns(path: Path, features: dict, images: list[str], where: str) -> tuple[dict, dict]:
    """One data file's numeric columns (checked against info.json) and its image-camera columns."""
    table = read_parquet(path, [*NUMERIC, *images])
    for name in (*REQUIRED, *images):
        if name not in table.column_names:
            raise DatasetError(f"{path}: no {name!r} column")
    columns = {}
    for name in NUMERIC:
        if name in table.column_names:
            columns[name] = numeric_column(table, name, str(path))
            _check_width(columns[name], name, features, path, where)
    if columns["index"].dtype.kind not in "iu":
        raise DatasetError(f"{path}: 'index' holds {columns['index'].dtype}, expected integers")
    return columns, {cam: table.column(cam).combine_chunks() for cam in images}


def read_data(root: Path, features: dict, images: list[str], where: str) -> tuple[dict, dict, int]:
    """Every data file's columns, joined and put in `index` order, and their row count."""
    import pyarrow as pa

    files = parquet_files(root, "data")
    if not files:
        raise DatasetError(f"{root}: no data/chunk-*/file-*.parquet")
    parts = [file_columns(f, features, images, where) for f in files]
    for f, (columns, _) in zip(files, parts, strict=True):
        if set(columns) != set(parts[0][0]):
            raise DatasetError(f"{f}: columns {sorted(columns)}, but {files[0]} has {sorted(parts[0][0])}")
    columns = {k: _joined([p[0][k] for p in parts]) for k in parts[0][0]}
    cells = {cam: pa.concat_arrays([p[1][cam] for p in parts]) for cam in images}
    index = columns.pop("index")[:, 0]
    if len(index) > 1 and not (np.diff(index) > 0).all():
        order = np.argsort(index, kind="stable")
        repeated = np.flatnonzero(np.diff(index[order]) == 0)
        if len(repeated):
            raise DatasetError(f"{root / 'data'}: 'index' {index[order][repeated[0]]} is on two rows")
        columns = {k: v[order] for k, v in columns.items()}
        cells = {k: v.take(pa.array(order)) for k, v in cells.items()}
    if SIM_STATE not in columns and "observation.sim_state" in columns:  # exports before it moved
        columns[SIM_STATE] = columns.pop("observation.sim_state")
    for name in ("next.reward", "next.done"):  # one value a row
        if name in columns:
            columns[name] = columns[name][:, 0]
    return columns, cells, len(index)


def _joined(arrays: list[np.ndarray]) -> np.ndarray:
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


# --- episodes ---------------------------------------------------------------------------------------
def _episode_fields(cameras: list[str]) -> list[str]:
    """The columns of meta/episodes this importer reads (not the per-episode stats)."""
    fields = ["episode_index", "dataset_from_index", "dataset_to_index", "tasks"]
    for cam in cameras:
        fields += [
            f"videos/{cam}/{k}" for k in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
        ]
    return fields


def episode_rows(root: Path, total: int, cameras: Sequence[str] = ()) -> list[dict]:
    """Every episode's row (with the file it came from, `where`), in order, ranges checked."""
    files = parquet_files(root, "meta/episodes")
    if not files:
        raise DatasetError(f"{root}: no meta/episodes/chunk-*/file-*.parquet: no episode boundaries")
    rows = []
    for f in files:
        table = read_parquet(f, _episode_fields(list(cameras)))
        if len(rows) + table.num_rows > total:  # each episode has a row of data at least
            raise DatasetError(f"{f}: more episodes than the {total} data rows")
        for row in table.to_pylist():
            index = row.get("episode_index")
            if not (isinstance(index, int) and index >= 0):
                raise DatasetError(f"{f}: 'episode_index' is {index!r}, expected an integer >= 0")
            rows.append(row | {"where": f"{f} episode {index}"})
    rows.sort(key=lambda r: r["episode_index"])
    end = 0
    for row in rows:
        lo, hi = row.get("dataset_from_index"), row.get("dataset_to_index")
        if not (isinstance(lo, int) and isinstance(hi, int) and end <= lo < hi <= total):
            raise DatasetError(
                f"{row['where']}: rows [{lo}, {hi}) must be in order, non-empty, not overlapping the previous "
                f"episode (which ends at {end}) and within the {total} data rows"
            )
        end = hi
    return rows


def _instruction(row: dict) -> str:
    tasks = row.get("tasks") or [""]
    if not isinstance(tasks, list) or not isinstance(tasks[0], str):
        raise DatasetError(f"{row['where']}: 'tasks' is {tasks!r}, expected a list of strings")
    return tasks[0]


# --- cameras ------------------------------------------------------------------------------------------
def frame_shape(feature: dict, cam: str, where: str) -> tuple[int, int]:
    """A camera's (height, width) from info.json: shape [H, W, 3], or in the order its names give."""
    shape, names = feature.get("shape"), feature.get("names")
    if not (isinstance(shape, list) and len(shape) == 3 and all(_count(s) for s in shape)):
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


# --- the import ---------------------------------------------------------------------------------------
def import_lerobot(
    root: str | Path, limit: int | None = None, fps: float | None = 20
) -> tuple[list[Episode], dict]:
    """Episodes (our layout) and the env args stored at export (empty for foreign datasets). `fps`: the
    rate the data must have (None: any)."""
    root = Path(root)
    info, where = read_info(root), str(root / "meta" / "info.json")
    if fps is not None and abs(info["fps"] - fps) > 1e-6:
        raise DatasetError(
            f"{where}: fps is {info['fps']}, but this data is used at {fps} Hz; refusing to misread it"
        )
    features = info["features"]
    cameras = {k: f["dtype"] for k, f in features.items() if f.get("dtype") in ("video", "image")}
    images = [k for k, d in cameras.items() if d == "image"]
    columns, cells, total = read_data(root, features, images, where)
    splits = state_splits(
        state_names(features["observation.state"], where),
        columns["observation.state"].shape[1],
        (info.get("vla") or {}).get("state_keys"),
        where,
    )
    rows = episode_rows(root, total, [k for k, d in cameras.items() if d == "video"])
    out = [episode(root, info, row, columns, cells, splits) for row in rows[:limit]]
    env_args = (info.get("vla") or {}).get("env_args") or rebuilt_env_args(out)
    return out, env_args


def episode(root: Path, info: dict, row: dict, columns: dict, cells: dict, splits: dict) -> Episode:
    """One episode's arrays (copies: writable, and not holding the whole column)."""
    lo, hi = row["dataset_from_index"], row["dataset_to_index"]
    n = hi - lo
    state = columns["observation.state"][lo:hi].astype(np.float32)
    obs = {key: state[:, a:b] for key, (a, b) in splits.items()}
    for cam, feature in info["features"].items():
        if feature.get("dtype") in ("video", "image"):
            obs[f"{cam.removeprefix('observation.images.')}{IMAGE_SUFFIX}"] = camera_frames(
                root, info, row, cam, cells
            )
    return Episode(
        obs,
        columns["action"][lo:hi].astype(np.float32),
        columns["next.reward"][lo:hi].astype(np.float64) if "next.reward" in columns else np.zeros(n),
        columns["next.done"][lo:hi].astype(np.int64) if "next.done" in columns else np.zeros(n, np.int64),
        columns[SIM_STATE][lo:hi].astype(np.float64) if SIM_STATE in columns else np.zeros((n, 1)),
        {"instruction": _instruction(row)},
    )


def camera_frames(root: Path, info: dict, row: dict, cam: str, cells: dict) -> np.ndarray:
    """One episode's frames of a camera, at most MAX_EPISODE_FRAMES of them: a bound on what one
    episode may allocate, whatever its files claim."""
    lo, hi = row["dataset_from_index"], row["dataset_to_index"]
    if hi - lo > MAX_EPISODE_FRAMES:
        raise DatasetError(
            f"{row['where']}: {hi - lo} rows, but at most {MAX_EPISODE_FRAMES} frames per episode are decoded"
        )
    feature = info["features"][cam]
    if feature["dtype"] == "video":
        return episode_video(root, info, row, cam, hi - lo)
    hw = frame_shape(feature, cam, str(root / "meta" / "info.json"))
    return image_frames(cells[cam], lo, hi, cam, hw, root / "data")


def rebuilt_env_args(episodes: list[Episode]) -> dict:
    """The env args LeRobot's tools drop with our `vla` block of info.json (merge, split, delete), rebuilt
    from the data: the task whose instruction the episodes carry. {} when no known task has it."""
    from vla.envs.tasks import TASKS

    instructions = {ep.attrs.get("instruction", "") for ep in episodes} if episodes else set()
    names = sorted(name for name, spec in TASKS.items() if spec.instruction in instructions)
    return {"env_name": names[0], "rebuilt_from": "the episodes' task instruction"} if len(names) == 1 else {}


def as_hdf5(root: str | Path, cache_dir: str | Path | None = None) -> Path:
    """A LeRobot folder as one of our HDF5 files, converted once and found again by a key of its files'
    names, sizes and mtimes (a changed dataset converts anew): what lets the data module train from it."""
    from vla.data.hdf5 import write_dataset

    root = Path(root)
    read_info(root)  # a clear error before anything is written
    stamp = sorted(
        (str(p.relative_to(root)), p.stat().st_size, p.stat().st_mtime_ns)
        for sub in ("meta", "data", "videos")
        for p in (root / sub).rglob("*")
        if p.is_file()
    )
    key = hashlib.sha256(json.dumps(stamp).encode()).hexdigest()[:12]
    out = Path(cache_dir or root.parent / ".vla_cache") / f"{root.name}-{key}.hdf5"
    if not out.exists():
        episodes, env_args = import_lerobot(root)
        write_dataset(out, episodes, env_args or {"env_name": root.name})
    return out
