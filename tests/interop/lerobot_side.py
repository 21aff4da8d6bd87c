"""The LeRobot side of `make test-interop`, run by the pinned lerobot in its own venv (.venv-lerobot):
LeRobot's own code reads our export, edits it with its dataset tools, normalizes with QUANTILES, and
writes a dataset of its own for us to import. Prints one JSON line of what it checked.

    .venv-lerobot/bin/python tests/interop/lerobot_side.py <our export> <reference.npz> <work dir>
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch


class PyAVReader:
    """torchvision.io.VideoReader as lerobot 0.4.4's "pyav" backend uses it (seek to the keyframe before a
    time, then frames as {"data": uint8 [C, H, W], "pts": seconds}), decoded by PyAV (its own FFmpeg).
    torchvision 0.29, the one that matches our torch, no longer has VideoReader, and torchcodec needs a
    system FFmpeg this machine lacks. LeRobot's own code still picks the frames for each timestamp."""

    def __init__(self, path: str, stream: str = "video") -> None:
        import av

        self.container = av.open(path)
        self.stream = self.container.streams.video[0]

    def seek(self, seconds: float, keyframes_only: bool = True) -> None:
        self.container.seek(int(seconds / self.stream.time_base), stream=self.stream, backward=True)

    def __iter__(self):
        for frame in self.container.decode(self.stream):
            data = torch.from_numpy(frame.to_ndarray(format="rgb24")).permute(2, 0, 1)
            yield {"data": data, "pts": float(frame.pts * self.stream.time_base)}


def frame_of(reference, i: int, camera: str) -> dict:
    """Frame i of the reference arrays as LeRobot's `add_frame` takes it (state, action, camera, task)."""
    return {
        "observation.state": reference["state"][i],
        "action": reference["action"][i],
        camera: reference["frames"][i].astype(np.uint8),
        "task": "lift the red cube",
    }


def install_video_reader() -> None:
    import torchvision

    if not hasattr(torchvision.io, "VideoReader"):
        torchvision.io.VideoReader = PyAVReader
        torchvision.set_video_backend = lambda backend: None


def main() -> None:
    ours, reference, work = Path(sys.argv[1]), np.load(sys.argv[2]), Path(sys.argv[3])
    import lerobot
    from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
    from lerobot.datasets.dataset_tools import delete_episodes, merge_datasets
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.processor.normalize_processor import NormalizerProcessorStep

    install_video_reader()
    start, out = time.time(), {"lerobot": lerobot.__version__}
    ds = LeRobotDataset("vla/ours", root=ours, video_backend="pyav")
    camera = "observation.images.agentview"
    assert ds.fps == 20 and ds.num_frames == len(reference["action"]), (ds.fps, ds.num_frames)
    worst = 0.0
    for i in range(ds.num_frames):  # every frame on the right index: state, action exactly, pixels closely
        item = ds[i]
        np.testing.assert_array_equal(item["observation.state"].numpy(), reference["state"][i])
        np.testing.assert_array_equal(item["action"].numpy(), reference["action"][i])
        pixels = (item[camera].permute(1, 2, 0).numpy() * 255).round()
        worst = max(worst, float(np.abs(pixels - reference["frames"][i]).mean()))
    assert worst < 8.0, worst
    out["frames_checked"], out["worst_frame_error"] = ds.num_frames, round(worst, 2)
    for stat in ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"):
        assert stat in ds.meta.stats["action"], stat
    # our per-episode stats against LeRobot's own computation on the same episode's data
    import pyarrow.parquet as pq
    from lerobot.datasets.compute_stats import compute_episode_stats

    first = pq.read_table(ours / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()[0]
    lo, hi = first["dataset_from_index"], first["dataset_to_index"]
    data = {k: reference[r][lo:hi] for k, r in (("observation.state", "state"), ("action", "action"))}
    theirs_stats = compute_episode_stats(data, {k: ds.meta.features[k] for k in data})
    worst_stat = 0.0
    for feature, stats in theirs_stats.items():
        for stat, value in stats.items():
            ours_value = np.asarray(first[f"stats/{feature}/{stat}"], np.float64)
            tol = 0.005 if stat.startswith("q") else 1e-5  # LeRobot's quantiles come from 5000-bin histograms
            np.testing.assert_allclose(
                ours_value, np.asarray(value, np.float64), atol=tol, err_msg=f"{feature}/{stat}"
            )
            worst_stat = max(worst_stat, float(np.abs(ours_value - np.asarray(value)).max()))
    out["episode_stats_worst_difference"] = round(worst_stat, 5)
    step = NormalizerProcessorStep(
        features={"action": PolicyFeature(FeatureType.ACTION, (reference["action"].shape[1],))},
        norm_map={FeatureType.ACTION: NormalizationMode.QUANTILES},
        stats=ds.meta.stats,
    )
    normalized = step._normalize_action(torch.as_tensor(reference["action"]), inverse=False)
    assert torch.isfinite(normalized).all()
    out["quantiles_normalized_range"] = [round(float(normalized.min()), 3), round(float(normalized.max()), 3)]
    kept = delete_episodes(ds, episode_indices=[0], output_dir=work / "deleted", repo_id="vla/deleted")
    kept = LeRobotDataset("vla/deleted", root=work / "deleted", video_backend="pyav")
    assert kept.num_episodes == ds.num_episodes - 1 and kept.meta.stats, kept.meta.stats
    # merge two H.264 exports (LeRobot's concat copies streams, so all inputs must share a codec: `kept` was
    # re-encoded by delete_episodes as AV1, and merging it with H.264 leaves metadata past the video's end)
    import shutil

    shutil.copytree(ours, work / "ours_copy")
    copy = LeRobotDataset("vla/ours_copy", root=work / "ours_copy", video_backend="pyav")
    merged = merge_datasets([ds, copy], output_repo_id="vla/merged", output_dir=work / "merged")
    merged = LeRobotDataset("vla/merged", root=work / "merged", video_backend="pyav")
    assert merged.num_episodes == 2 * ds.num_episodes and merged.meta.stats
    last = merged[merged.num_frames - 1]  # the second half's frames decode at their merged timestamps
    pixels = (last[camera].permute(1, 2, 0).numpy() * 255).round()
    assert float(np.abs(pixels - reference["frames"][-1]).mean()) < 8.0
    out["deleted_episodes"], out["merged_episodes"] = kept.num_episodes, merged.num_episodes
    # append an episode to an export with LeRobot's writer, reopened on the folder, then reload it
    shutil.copytree(ours, work / "appended")
    grown = LeRobotDataset("vla/appended", root=work / "appended", video_backend="pyav")
    for i in range(10):
        grown.add_frame(
            {
                **frame_of(reference, i, camera),
                "sim_state": np.zeros(grown.features["sim_state"]["shape"], np.float64),
                "next.reward": np.zeros(1, np.float32),
                "next.done": np.array([i == 9]),
            }
        )
    grown.save_episode()
    grown.finalize()
    grown = LeRobotDataset("vla/appended", root=work / "appended", video_backend="pyav")
    assert grown.num_episodes == ds.num_episodes + 1, grown.num_episodes
    _ = grown[grown.num_frames - 1]
    out["appended_episodes"] = grown.num_episodes
    # the other direction: a dataset written by LeRobot's own API, for our importer
    h, w = reference["frames"].shape[1:3]
    features = {
        "observation.state": {"dtype": "float32", "shape": (reference["state"].shape[1],), "names": None},
        "action": {"dtype": "float32", "shape": (reference["action"].shape[1],), "names": None},
        camera: {"dtype": "video", "shape": (h, w, 3), "names": ["height", "width", "channels"]},
    }
    theirs = LeRobotDataset.create(
        "vla/theirs", fps=20, features=features, root=work / "theirs", use_videos=True
    )
    for _ in range(2):  # two episodes
        for i in range(10):
            theirs.add_frame(frame_of(reference, i, camera))
        theirs.save_episode()
    theirs.finalize()
    out["theirs_episodes"] = LeRobotDataset(
        "vla/theirs", root=work / "theirs", video_backend="pyav"
    ).num_episodes
    out["seconds"] = round(time.time() - start, 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
