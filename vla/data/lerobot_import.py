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

The steps live beside this module: info.json and path templates in lerobot_format, the parquet rows in
lerobot_parquet, the camera frames in lerobot_video.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from vla.data.hdf5 import DatasetError, Episode
from vla.data.lerobot_format import SIM_STATE, camera_key, read_info, state_names, state_splits
from vla.data.lerobot_parquet import episode_rows, read_data
from vla.data.lerobot_video import episode_video, frame_shape, image_frames

MAX_EPISODE_FRAMES = 36_000  # frames decoded per episode and camera: 30 minutes at 20 Hz


def is_lerobot_dir(path: str | Path) -> bool:
    return (Path(path) / "meta" / "info.json").exists()


# --- the import ---------------------------------------------------------------------------------------
def import_lerobot(
    root: str | Path, limit: int | None = None, fps: float | None = 20
) -> tuple[list[Episode], dict]:
    """Episodes (our layout) and the env args stored at export (empty for foreign datasets). `fps`: the
    rate the data must have (None: any)."""
    root = Path(root)
    info, where = info_at_rate(root, fps), str(root / "meta" / "info.json")
    columns, cells, total = read_data(root, info["features"], cameras_of(info, "image"), where)
    splits = _state_columns(info, columns["observation.state"].shape[1], where)
    rows = episode_rows(root, total, cameras_of(info, "video"))
    out = [episode(root, info, row, columns, cells, splits) for row in rows[:limit]]
    return out, _env_args(info, out)


def info_at_rate(root: Path, fps: float | None) -> dict:
    """info.json, checked, at the rate the data is used at: resampling would change the actions'
    meaning, so another rate is refused."""
    info = read_info(root)
    if fps is not None and abs(info["fps"] - fps) > 1e-6:
        raise DatasetError(
            f"{root / 'meta' / 'info.json'}: fps is {info['fps']}, but this data is used at {fps} Hz; "
            "refusing to misread it"
        )
    return info


def cameras_of(info: dict, dtype: str) -> list[str]:
    """The camera features of one kind (`video`: mp4 files, `image`: PNG cells in the data)."""
    return [k for k, f in info["features"].items() if f.get("dtype") == dtype]


def _state_columns(info: dict, width: int, where: str) -> dict[str, tuple[int, int]]:
    """Each state key's columns of observation.state, from its names (and our export's state keys)."""
    names = state_names(info["features"]["observation.state"], where)
    return state_splits(names, width, (info.get("vla") or {}).get("state_keys"), where)


def _env_args(info: dict, episodes: list[Episode]) -> dict:
    """The env args our export stored, else those the episodes' instruction names."""
    return (info.get("vla") or {}).get("env_args") or rebuilt_env_args(episodes)


def episode(root: Path, info: dict, row: dict, columns: dict, cells: dict, splits: dict) -> Episode:
    """One episode's arrays (copies: writable, and not holding the whole column)."""
    lo, hi = row["dataset_from_index"], row["dataset_to_index"]
    n = hi - lo
    state = columns["observation.state"][lo:hi].astype(np.float32)
    obs = {key: state[:, a:b] for key, (a, b) in splits.items()}
    for cam, feature in info["features"].items():
        if feature.get("dtype") in ("video", "image"):
            obs[camera_key(cam)] = camera_frames(root, info, row, cam, cells)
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


def _instruction(row: dict) -> str:
    tasks = row.get("tasks") or [""]
    if not isinstance(tasks, list) or not isinstance(tasks[0], str):
        raise DatasetError(f"{row['where']}: 'tasks' is {tasks!r}, expected a list of strings")
    return tasks[0]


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
