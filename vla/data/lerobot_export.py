"""Our robomimic-layout demonstrations as a LeRobotDataset v3.0 (the layout: vla.data.lerobot_format),
written natively (pyarrow for parquet, imageio-ffmpeg for mp4) so that they can feed LeRobot, openpi or
GR00T training; vla.data.lerobot_import reads theirs. The `lerobot` package itself needs Python >= 3.12
and numpy >= 2, which this project's pins exclude.

Our state keys travel as one `observation.state` vector whose `names` are `<key>.<i>`, so an import
splits it back; the MuJoCo state as `sim_state` (float64, for exact replays; outside `observation.*`, which
LeRobot feeds to a policy). Every file is written under a temporary directory that is renamed when
complete.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vla.data.hdf5 import DatasetError, Episode, episode_content
from vla.data.lerobot_format import (
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_PATH,
    SIM_STATE,
    VIDEO_PATH,
    camera_feature,
)
from vla.data.lerobot_video import video_feature, write_video
from vla.utils.fingerprint import code_version, combine
from vla.utils.io import atomic_dir

if TYPE_CHECKING:
    import pyarrow as pa

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
ACTION_NAMES = ["dx", "dy", "dz", "rx", "ry", "rz", "gripper"]


def export_lerobot(
    episodes: Sequence[Episode],
    out_dir: str | Path,
    task: str,
    fps: int = 20,
    state_keys: Sequence[str] | None = None,
    robot_type: str = "panda",
    env_args: dict | None = None,
    overwrite: bool = False,
    source: dict | None = None,
) -> Path:
    """Write `episodes` as a LeRobotDataset v3.0 at `out_dir`, swapped in once complete. An existing
    `out_dir` is replaced only when it is a previous export and `overwrite` is set (never a folder vla did
    not write: vla.utils.io.atomic_dir). info.json's `vla.provenance` (`export_provenance`) cites the
    episodes' content and the `source` dataset's recorded provenance (vla.data.hdf5.read_provenance)."""
    cameras, keys, names = _layout(episodes, state_keys)
    final = Path(out_dir)
    with atomic_dir(final, "lerobot dataset", overwrite, recognise=_is_our_export) as tmp:
        columns = [_episode_columns(ep, keys) for ep in episodes]
        _write_data(tmp, columns, fps)
        _write_episodes(tmp, _episode_rows(episodes, columns, cameras, task, fps), task)
        features = _features(names, columns[0])
        stats = _dataset_stats(columns)
        for cam in cameras:
            features[camera_feature(cam)], stats[camera_feature(cam)] = _write_camera(tmp, episodes, cam, fps)
        vla = {"state_keys": keys, "cameras": cameras, "env_args": env_args or {}}
        vla["provenance"] = export_provenance(episodes, source)
        _write_json(tmp / "meta" / "info.json", _info(len(episodes), columns, features, fps, robot_type, vla))
        _write_json(tmp / "meta" / "stats.json", stats)
    return final


# --- the episodes' columns ----------------------------------------------------------------------------
def _layout(
    episodes: Sequence[Episode], state_keys: Sequence[str] | None
) -> tuple[list[str], list[str], list[str]]:
    """The cameras (uint8 [T, H, W, C] observations), the state keys (default: every other [T, D]
    observation) and the state's column names the export writes, read from the first episode before
    anything is written; no episodes is an error."""
    if not episodes:
        raise DatasetError("export_lerobot: no episodes to write")
    first = episodes[0]
    cameras = [k for k, v in first.obs.items() if v.ndim == 4 and v.dtype == np.uint8]
    keys = list(state_keys or [k for k, v in first.obs.items() if k not in cameras and v.ndim == 2])
    names = [f"{k}.{i}" for k in keys for i in range(first.obs[k].shape[1])]
    return cameras, keys, names


def _episode_columns(ep: Episode, keys: Sequence[str]) -> dict[str, np.ndarray]:
    """One episode's per-frame features in the dtypes the data parquet holds."""
    return {
        "observation.state": np.concatenate([ep.obs[k] for k in keys], axis=1).astype(np.float32),
        SIM_STATE: ep.states.astype(np.float64),
        "action": ep.actions.astype(np.float32),
        "next.reward": ep.rewards.astype(np.float32),
        "next.done": ep.dones.astype(bool),
    }


def _fixed(values: np.ndarray, kind: pa.DataType) -> pa.Array:
    """A [rows, width] array as arrow fixed-size lists, as LeRobot stores vectors."""
    import pyarrow as pa

    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), kind), values.shape[1])


def _data_table(columns: list[dict[str, np.ndarray]], fps: int) -> pa.Table:
    """One row per frame, every episode's in turn, with LeRobot's index columns."""
    import pyarrow as pa

    joined = {k: np.concatenate([c[k] for c in columns]) for k in columns[0]}
    frame = np.concatenate([np.arange(len(c["action"])) for c in columns])
    episode = np.concatenate([np.full(len(c["action"]), e) for e, c in enumerate(columns)])
    return pa.table(
        {
            "observation.state": _fixed(joined["observation.state"], pa.float32()),
            SIM_STATE: _fixed(joined[SIM_STATE], pa.float64()),
            "action": _fixed(joined["action"], pa.float32()),
            "next.reward": joined["next.reward"],
            "next.done": joined["next.done"],
            "timestamp": (frame / fps).astype(np.float32),
            "frame_index": frame.astype(np.int64),
            "episode_index": episode.astype(np.int64),
            "index": np.arange(len(frame), dtype=np.int64),
            "task_index": np.zeros(len(frame), dtype=np.int64),
        }
    )


def _write_data(tmp: Path, columns: list[dict[str, np.ndarray]], fps: int) -> None:
    """data/chunk-000/file-000.parquet: every frame of every episode."""
    import pyarrow.parquet as pq

    path = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True)
    pq.write_table(_data_table(columns, fps), path)


# --- statistics -------------------------------------------------------------------------------------
def _stats(values: np.ndarray) -> dict:
    """LeRobot's statistics of a feature: min, max, mean, std, count and the quantiles its QUANTILES
    normalizer reads (q01 ... q99)."""
    flat = values.reshape(len(values), -1).astype(np.float64)
    return {
        "min": flat.min(0).tolist(),
        "max": flat.max(0).tolist(),
        "mean": flat.mean(0).tolist(),
        "std": flat.std(0).tolist(),
        "count": [len(values)],
        **{
            name: np.quantile(flat, q, axis=0, method="inverted_cdf").tolist()
            for name, q in QUANTILES.items()
        },
    }


def _image_stats(frames: np.ndarray) -> dict:
    """Per channel, in [0, 1], shaped [3, 1, 1] as LeRobot keeps image statistics."""
    x = frames.reshape(-1, 3).astype(np.float64) / 255.0
    per = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0)}
    per |= {name: np.quantile(x, q, axis=0, method="inverted_cdf") for name, q in QUANTILES.items()}
    return {k: v.reshape(3, 1, 1).tolist() for k, v in per.items()} | {"count": [len(frames)]}


def _dataset_stats(columns: list[dict[str, np.ndarray]]) -> dict:
    """stats.json's state and action statistics over every frame (the cameras' follow with their videos)."""
    return {k: _stats(np.concatenate([c[k] for c in columns])) for k in ("observation.state", "action")}


def _per_episode_values(cols: dict[str, np.ndarray], e: int, start: int, fps: int) -> dict:
    """Every feature LeRobot keeps per-episode stats of (an appended episode must match), as [T, width]."""
    t = len(cols["action"])
    steps = np.arange(t)
    return {
        "observation.state": cols["observation.state"],
        SIM_STATE: cols[SIM_STATE],
        "action": cols["action"],
        "next.reward": cols["next.reward"][:, None],
        "next.done": cols["next.done"][:, None],
        "timestamp": (steps / fps)[:, None],
        "frame_index": steps[:, None],
        "episode_index": np.full((t, 1), e),
        "index": (start + steps)[:, None],
        "task_index": np.zeros((t, 1)),
    }


# --- the episodes metadata ----------------------------------------------------------------------------
def _camera_fields(feature: str, frames: np.ndarray, start: int, end: int, fps: int) -> dict:
    """An episode's image stats of a camera and its span [start, end) of that camera's one video file."""
    return {
        **{f"stats/{feature}/{k}": v for k, v in _image_stats(frames).items()},
        f"videos/{feature}/chunk_index": 0,
        f"videos/{feature}/file_index": 0,
        f"videos/{feature}/from_timestamp": start / fps,
        f"videos/{feature}/to_timestamp": end / fps,
    }


def _episode_row(
    ep: Episode, cols: dict[str, np.ndarray], e: int, start: int, cameras: list[str], task: str, fps: int
) -> dict:
    """meta/episodes' row of episode `e`, whose frames start at data row `start`."""
    t = len(ep)
    row = {
        "episode_index": e,
        "tasks": [task],
        "length": t,
        "data/chunk_index": 0,
        "data/file_index": 0,
        "dataset_from_index": start,
        "dataset_to_index": start + t,
        "meta/episodes/chunk_index": 0,
        "meta/episodes/file_index": 0,
    }
    for feature, values in _per_episode_values(cols, e, start, fps).items():
        row |= {f"stats/{feature}/{k}": v for k, v in _stats(values).items()}
    for cam in cameras:
        row |= _camera_fields(camera_feature(cam), ep.obs[cam], start, start + t, fps)
    return row


def _episode_rows(
    episodes: Sequence[Episode], columns: list[dict], cameras: list[str], task: str, fps: int
) -> list[dict]:
    """Every episode's row, each starting where the previous one's frames end."""
    rows, start = [], 0
    for e, (ep, cols) in enumerate(zip(episodes, columns, strict=True)):
        rows.append(_episode_row(ep, cols, e, start, cameras, task, fps))
        start += len(ep)
    return rows


def _tasks_table(tasks: list[str]) -> pa.Table:
    """tasks.parquet with the task strings as a pandas index named `task`, as LeRobot reads it."""
    import pyarrow as pa

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "vla"},
        "pandas_version": "2.2.0",
    }
    schema = pa.schema([("task_index", pa.int64()), ("task", pa.string())]).with_metadata(
        {"pandas": json.dumps(pandas_meta)}
    )
    return pa.table({"task_index": list(range(len(tasks))), "task": tasks}, schema=schema)


def _write_episodes(tmp: Path, rows: list[dict], task: str) -> None:
    """meta/episodes/chunk-000/file-000.parquet (one row per episode) and meta/tasks.parquet."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    (tmp / EPISODES_PATH).parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(rows), tmp / EPISODES_PATH)
    pq.write_table(_tasks_table([task]), tmp / "meta" / "tasks.parquet")


# --- videos and info.json ---------------------------------------------------------------------------
def _write_camera(tmp: Path, episodes: Sequence[Episode], cam: str, fps: int) -> tuple[dict, dict]:
    """A camera's one video file (every episode back to back): its info.json feature and its stats."""
    feature = camera_feature(cam)
    frames = np.concatenate([ep.obs[cam] for ep in episodes])
    write_video(tmp / VIDEO_PATH.format(video_key=feature, chunk_index=0, file_index=0), frames, fps)
    return video_feature(frames, fps), _image_stats(frames)


def _features(names: list[str], cols: dict[str, np.ndarray]) -> dict:
    """info.json's features of the data parquet (the cameras' are added as their videos are written)."""
    width = cols["action"].shape[1]
    return {
        "observation.state": {"dtype": "float32", "shape": [len(names)], "names": names},
        SIM_STATE: {"dtype": "float64", "shape": [cols[SIM_STATE].shape[1]], "names": None},
        "action": {"dtype": "float32", "shape": [width], "names": ACTION_NAMES[:width]},
        "next.reward": {"dtype": "float32", "shape": [1], "names": None},
        "next.done": {"dtype": "bool", "shape": [1], "names": None},
        **{
            k: {"dtype": "int64" if k != "timestamp" else "float32", "shape": [1], "names": None}
            for k in INDEX_FEATURES
        },
    }


def _info(episodes: int, columns: list[dict], features: dict, fps: int, robot_type: str, vla: dict) -> dict:
    """meta/info.json: totals, the path templates, the features and our `vla` block."""
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": robot_type,
        "total_episodes": episodes,
        "total_frames": sum(len(c["action"]) for c in columns),
        "total_tasks": 1,
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": fps,
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if vla["cameras"] else None,
        "features": features,
        "vla": vla,
    }


def _write_json(path: Path, value: dict) -> None:
    path.write_text(json.dumps(value, indent=2) + "\n")


def export_provenance(episodes: Sequence[Episode], source: dict | None) -> dict:
    """What an export records of its making: the episodes' content hash (equal to the source file's
    `content` when every demo of it is exported), the source's fingerprint and what made it (None for a
    source that records none), and the code that exported it."""
    made = {k: source.get(k) for k in ("fingerprint", "content", "config", "code")} if source else None
    return {
        "content": combine(episode_content(ep) for ep in episodes),
        "source": made,
        "code": code_version(),
    }


def _is_our_export(path: Path) -> bool:
    """An export written before output markers existed: a v3 info.json with our `vla` block."""
    try:
        return "vla" in json.loads((path / "meta" / "info.json").read_text())
    except (OSError, ValueError, TypeError):
        return False
