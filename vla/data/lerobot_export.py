"""LeRobotDataset v3.0, written and read natively (pyarrow for parquet, imageio-ffmpeg for mp4), so our
robomimic-layout demonstrations can feed LeRobot, openpi or GR00T training and theirs can feed ours. The
`lerobot` package itself needs Python >= 3.12 and numpy >= 2, which this project's pins exclude.

    meta/info.json                                   codebase_version v3.0, fps, features, path templates
    meta/stats.json                                  per feature: min, max, mean, std, count
    meta/tasks.parquet                               task strings (the index) -> task_index
    meta/episodes/chunk-000/file-000.parquet         one row per episode: length, row range, video spans
    data/chunk-000/file-000.parquet                  one row per frame
    videos/observation.images.<cam>/chunk-000/file-000.mp4   every episode of a camera, back to back

Our state keys travel as one `observation.state` vector whose `names` are `<key>.<i>`, so an import
splits it back; the MuJoCo state as `sim_state` (float64, for exact replays; outside `observation.*`, which LeRobot
feeds to a policy). Every file is
written under a temporary directory that is renamed when complete.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vla.data.hdf5 import DatasetError, Episode, episode_content
from vla.utils.fingerprint import code_version, combine
from vla.utils.io import atomic_dir

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PIX_FMT, VIDEO_GOP = "yuv420p", 2  # LeRobot's encoding defaults
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
IMAGE_SUFFIX = "_image"
SIM_STATE = "sim_state"  # not observation.*: LeRobot treats every observation.* key as a policy input


def _camera_feature(key: str) -> str:
    return f"observation.images.{key.removesuffix(IMAGE_SUFFIX)}"


QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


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


def _tasks_table(tasks: list[str]):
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
    import imageio.v2 as imageio
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not episodes:
        raise DatasetError("export_lerobot: no episodes to write")
    first = episodes[0]
    cameras = [k for k, v in first.obs.items() if v.ndim == 4 and v.dtype == np.uint8]
    keys = list(state_keys or [k for k, v in first.obs.items() if k not in cameras and v.ndim == 2])
    names = [f"{k}.{i}" for k in keys for i in range(first.obs[k].shape[1])]
    final = Path(out_dir)
    with atomic_dir(final, "lerobot dataset", overwrite, recognise=_is_our_export) as tmp:
        columns: dict[str, list] = {
            c: [] for c in ("state", "action", "sim", "reward", "done", "frame", "episode")
        }
        rows, start = [], 0
        for e, ep in enumerate(episodes):
            t = len(ep)
            columns["state"].append(np.concatenate([ep.obs[k] for k in keys], axis=1).astype(np.float32))
            columns["action"].append(ep.actions.astype(np.float32))
            columns["sim"].append(ep.states.astype(np.float64))
            columns["reward"].append(ep.rewards.astype(np.float32))
            columns["done"].append(ep.dones.astype(bool))
            columns["frame"].append(np.arange(t))
            columns["episode"].append(np.full(t, e))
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
            steps = np.arange(t)
            per_episode = {  # every feature LeRobot keeps per-episode stats of (an appended episode must match)
                "observation.state": columns["state"][-1],
                SIM_STATE: columns["sim"][-1],
                "action": columns["action"][-1],
                "next.reward": columns["reward"][-1][:, None],
                "next.done": columns["done"][-1][:, None],
                "timestamp": (steps / fps)[:, None],
                "frame_index": steps[:, None],
                "episode_index": np.full((t, 1), e),
                "index": (start + steps)[:, None],
                "task_index": np.zeros((t, 1)),
            }
            for feature, values in per_episode.items():
                row |= {f"stats/{feature}/{k}": v for k, v in _stats(values).items()}
            for cam in cameras:
                feature = _camera_feature(cam)
                row |= {f"stats/{feature}/{k}": v for k, v in _image_stats(ep.obs[cam]).items()}
                row |= {
                    f"videos/{feature}/chunk_index": 0,
                    f"videos/{feature}/file_index": 0,
                    f"videos/{feature}/from_timestamp": start / fps,
                    f"videos/{feature}/to_timestamp": (start + t) / fps,
                }
            rows.append(row)
            start += t
        state, action, sim = (np.concatenate(columns[k]) for k in ("state", "action", "sim"))
        frame = np.concatenate(columns["frame"])

        def fixed(values: np.ndarray, kind):
            return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1), kind), values.shape[1])

        data = pa.table(
            {
                "observation.state": fixed(state, pa.float32()),
                SIM_STATE: fixed(sim, pa.float64()),
                "action": fixed(action, pa.float32()),
                "next.reward": np.concatenate(columns["reward"]),
                "next.done": np.concatenate(columns["done"]),
                "timestamp": (frame / fps).astype(np.float32),
                "frame_index": frame.astype(np.int64),
                "episode_index": np.concatenate(columns["episode"]).astype(np.int64),
                "index": np.arange(len(frame), dtype=np.int64),
                "task_index": np.zeros(len(frame), dtype=np.int64),
            }
        )
        (tmp / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
        (tmp / "data" / "chunk-000").mkdir(parents=True)
        pq.write_table(data, tmp / DATA_PATH.format(chunk_index=0, file_index=0))
        pq.write_table(pa.Table.from_pylist(rows), tmp / EPISODES_PATH)
        pq.write_table(_tasks_table([task]), tmp / "meta" / "tasks.parquet")

        features = {
            "observation.state": {"dtype": "float32", "shape": [len(names)], "names": names},
            SIM_STATE: {"dtype": "float64", "shape": [sim.shape[1]], "names": None},
            "action": {
                "dtype": "float32",
                "shape": [action.shape[1]],
                "names": ["dx", "dy", "dz", "rx", "ry", "rz", "gripper"][: action.shape[1]],
            },
            "next.reward": {"dtype": "float32", "shape": [1], "names": None},
            "next.done": {"dtype": "bool", "shape": [1], "names": None},
            **{
                k: {"dtype": "int64" if k != "timestamp" else "float32", "shape": [1], "names": None}
                for k in ("timestamp", "frame_index", "episode_index", "index", "task_index")
            },
        }
        stats = {"observation.state": _stats(state), "action": _stats(action)}
        for cam in cameras:
            feature = _camera_feature(cam)
            frames = np.concatenate([ep.obs[cam] for ep in episodes])
            path = tmp / VIDEO_PATH.format(video_key=feature, chunk_index=0, file_index=0)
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
            h, w_, c = frames.shape[1:]
            features[feature] = {
                "dtype": "video",
                "shape": [h, w_, c],
                "names": ["height", "width", "channels"],
                "info": {
                    "video.fps": fps,
                    "video.codec": "h264",
                    "video.pix_fmt": VIDEO_PIX_FMT,
                    "video.g": VIDEO_GOP,
                    "video.height": h,
                    "video.width": w_,
                },
            }
            stats[feature] = _image_stats(frames)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": len(episodes),
            "total_frames": len(frame),
            "total_tasks": 1,
            "chunks_size": 1000,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 500,
            "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if cameras else None,
            "features": features,
            "vla": {
                "state_keys": keys,
                "cameras": cameras,
                "env_args": env_args or {},
                "provenance": export_provenance(episodes, source),
            },
        }
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=2) + "\n")
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=2) + "\n")
    return final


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
