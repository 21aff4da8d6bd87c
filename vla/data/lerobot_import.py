"""LeRobotDataset v3.0 folders into our episodes, read so that nothing is misread without an error.

- Every episode's rows come from its `dataset_from_index..dataset_to_index` range, which must be in order,
  inside the data and not overlapping; every camera's frames from that episode's own
  `videos/<key>/chunk_index` / `file_index` file, at its `from_timestamp`.
- `fps` is read and must be the one asked for (our control rate): resampling would change the actions'
  meaning, so a dataset at another rate is refused, never trained on at the wrong rate.
- File paths come from info.json's templates with the documented fields only (`{video_key}`,
  `{chunk_index}`, `{file_index}`, integer format specs) and must resolve inside the dataset folder.
- State names as LeRobot writes them: a list, a dict of lists, or dotted `<key>.<i>` names; their count
  must equal the state's width. `image` cameras (PNG bytes in the parquet) and `video` cameras both load.
- Each error names the file and the field.
"""

from __future__ import annotations

import hashlib
import io
import json
import string
from pathlib import Path
from typing import Any

import numpy as np

from vla.data.hdf5 import DatasetError, Episode
from vla.data.lerobot import IMAGE_SUFFIX, SIM_STATE

TEMPLATE_FIELDS = {"video_key", "chunk_index", "file_index"}


def is_lerobot_dir(path: str | Path) -> bool:
    return (Path(path) / "meta" / "info.json").exists()


def _need(mapping: dict, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in mapping:
        raise DatasetError(f"{where}: no {key!r} field")
    value = mapping[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise DatasetError(f"{where}: {key!r} is {value!r}, expected {getattr(kind, '__name__', kind)}")
    return value


def read_info(root: str | Path) -> dict:
    path = Path(root) / "meta" / "info.json"
    if not path.exists():
        raise DatasetError(f"{root}: no meta/info.json, not a LeRobotDataset folder")
    try:
        info = json.loads(path.read_bytes().decode("utf-8"))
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
    fps = _need(info, "fps", str(path), (int, float))
    if fps <= 0:
        raise DatasetError(f"{path}: fps is {fps}, expected a positive rate")
    return info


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
        if spec and not spec.rstrip("d").isdigit():
            raise DatasetError(f"{where}: template {template!r} has format spec {spec!r}; only e.g. 03d")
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


def episode_rows(root: Path, total: int) -> list[dict]:
    import pyarrow.parquet as pq

    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{root}: no meta/episodes/chunk-*/file-*.parquet: no episode boundaries")
    rows = sorted((r for f in files for r in pq.read_table(f).to_pylist()), key=lambda r: r["episode_index"])
    end = 0
    for row in rows:
        where = f"{root / 'meta' / 'episodes'} episode {row.get('episode_index')}"
        lo, hi = row.get("dataset_from_index"), row.get("dataset_to_index")
        if not (isinstance(lo, int) and isinstance(hi, int) and end <= lo < hi <= total):
            raise DatasetError(
                f"{where}: rows [{lo}, {hi}) must be in order, non-empty, not overlapping the previous "
                f"episode (which ends at {end}) and within the {total} data rows"
            )
        end = hi
    return rows


def _decode(cell: Any, camera: str, where: str) -> np.ndarray:
    """An `image` feature's cell ({bytes, path}, PNG or JPEG) as uint8 [H, W, 3]."""
    from PIL import Image

    if not isinstance(cell, dict) or not isinstance(cell.get("bytes"), bytes):
        raise DatasetError(f"{where}: {camera} holds {type(cell).__name__}, expected image bytes")
    return np.asarray(Image.open(io.BytesIO(cell["bytes"])).convert("RGB"))


def _frames(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    try:
        import av  # noqa: F401

        return iio.imread(path, plugin="pyav")
    except ImportError:
        return iio.imread(path)


def import_lerobot(
    root: str | Path, limit: int | None = None, fps: float | None = 20
) -> tuple[list[Episode], dict]:
    """Episodes (our layout) and the env args stored at export (empty for foreign datasets). `fps`: the
    rate the data must have (None: any)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    root = Path(root)
    info, where = read_info(root), str(root / "meta" / "info.json")
    if fps is not None and abs(info["fps"] - fps) > 1e-6:
        raise DatasetError(
            f"{where}: fps is {info['fps']}, but this data is used at {fps} Hz; refusing to misread it"
        )
    files = sorted((root / "data").glob("chunk-*/file-*.parquet"))
    if not files:
        raise DatasetError(f"{root}: no data/chunk-*/file-*.parquet")
    table = pa.concat_tables([pq.read_table(f) for f in files])
    features = info["features"]
    state_shape = (features["observation.state"].get("shape") or [None])[0]
    for key in ("observation.state", "action", "index"):
        if key not in table.column_names:
            raise DatasetError(f"{files[0]}: no {key!r} column")
    columns = {
        c: np.asarray(table.column(c).to_pylist())
        for c in (
            "observation.state",
            "action",
            SIM_STATE,
            "observation.sim_state",
            "next.reward",
            "next.done",
            "index",
        )
        if c in table.column_names
    }
    if SIM_STATE not in columns and "observation.sim_state" in columns:  # exports before it moved
        columns[SIM_STATE] = columns.pop("observation.sim_state")
    order = np.argsort(columns["index"])
    columns = {k: v[order] for k, v in columns.items()}
    width = columns["observation.state"].shape[1]
    if state_shape is not None and state_shape != width:
        raise DatasetError(f"{where}: observation.state shape [{state_shape}], the data has {width} columns")
    splits = state_splits(
        state_names(features["observation.state"], where),
        width,
        (info.get("vla") or {}).get("state_keys"),
        where,
    )
    cameras = {k: f["dtype"] for k, f in features.items() if f.get("dtype") in ("video", "image")}
    images = {
        k: np.asarray(table.column(k).to_pylist(), dtype=object)[order]
        for k, d in cameras.items()
        if d == "image"
    }
    videos: dict[tuple[str, int, int], np.ndarray] = {}
    out = []
    for row in episode_rows(root, len(order))[:limit]:
        lo, hi = row["dataset_from_index"], row["dataset_to_index"]
        state = columns["observation.state"][lo:hi].astype(np.float32)
        obs = {key: state[:, a:b] for key, (a, b) in splits.items()}
        for cam, dtype in cameras.items():
            name = f"{cam.removeprefix('observation.images.')}{IMAGE_SUFFIX}"
            if dtype == "image":
                obs[name] = np.stack([_decode(cell, cam, where) for cell in images[cam][lo:hi]])
                continue
            at = (cam, row.get(f"videos/{cam}/chunk_index", 0), row.get(f"videos/{cam}/file_index", 0))
            if at not in videos:
                path = template_path(
                    root, info.get("video_path"), where, video_key=cam, chunk_index=at[1], file_index=at[2]
                )
                videos[at] = _frames(path)
            video_fps = (features[cam].get("info") or {}).get("video.fps", info["fps"])
            first = round(row[f"videos/{cam}/from_timestamp"] * video_fps)
            frames = videos[at][first : first + hi - lo]
            if len(frames) != hi - lo:
                raise DatasetError(
                    f"{where}: {cam} has {len(frames)} frames for episode {row['episode_index']}'s {hi - lo} rows"
                )
            obs[name] = frames
        n = hi - lo
        out.append(
            Episode(
                obs,
                columns["action"][lo:hi].astype(np.float32),
                columns.get("next.reward", np.zeros(len(order)))[lo:hi].astype(np.float64),
                columns.get("next.done", np.zeros(len(order)))[lo:hi].astype(np.int64),
                columns[SIM_STATE][lo:hi] if SIM_STATE in columns else np.zeros((n, 1)),
                {"instruction": (row.get("tasks") or [""])[0]},
            )
        )
    env_args = (info.get("vla") or {}).get("env_args") or rebuilt_env_args(out)
    return out, env_args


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
