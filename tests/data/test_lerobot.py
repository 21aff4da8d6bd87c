"""LeRobotDataset v3.0 export and import: the layout LeRobot reads, a round trip against our HDF5, and
training data from a LeRobot folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vla.data.hdf5 import DatasetError, Episode, read_dataset, write_dataset

pq = pytest.importorskip("pyarrow.parquet")


def episodes(n: int = 2, camera: bool = True) -> list[Episode]:
    rng = np.random.default_rng(0)
    out = []
    for e in range(n):
        t = 12 + 3 * e
        obs = {
            "robot0_eef_pos": rng.normal(size=(t, 3)).astype(np.float32),
            "object-state": rng.normal(size=(t, 5)).astype(np.float32),
        }
        if camera:  # smooth images: lossy video keeps them close
            ramp = np.linspace(0, 255, 32, dtype=np.float32)
            frame = np.stack(np.broadcast_arrays(ramp[None, :], ramp[:, None], np.full((32, 32), 128.0)), -1)
            obs["agentview_image"] = np.stack([np.roll(frame, i, axis=1) for i in range(t)]).astype(np.uint8)
        actions = rng.uniform(-1, 1, size=(t, 7)).astype(np.float32)
        dones = np.zeros(t, np.int64)
        dones[-1] = 1
        out.append(Episode(obs, actions, rng.normal(size=t), dones, rng.normal(size=(t, 9))))
    return out


def test_export_writes_the_v3_layout(tmp_path: Path) -> None:
    from vla.data.lerobot_export import export_lerobot

    root = export_lerobot(episodes(), tmp_path / "ds", task="lift the cube", env_args={"env_name": "Lift"})
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2 and info["total_frames"] == 27
    assert info["features"]["observation.state"]["names"][:2] == ["robot0_eef_pos.0", "robot0_eef_pos.1"]
    assert info["features"]["observation.images.agentview"]["dtype"] == "video"
    data = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet")
    assert data.num_rows == 27 and data.column("episode_index").to_pylist()[12] == 1
    rows = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    assert (rows[1]["dataset_from_index"], rows[1]["dataset_to_index"], rows[1]["length"]) == (12, 27, 15)
    assert rows[1]["videos/observation.images.agentview/from_timestamp"] == pytest.approx(12 / 20)
    tasks = pq.read_table(root / "meta" / "tasks.parquet")
    assert tasks.column("task").to_pylist() == ["lift the cube"]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats = json.loads((root / "meta" / "stats.json").read_text())
    assert len(stats["action"]["mean"]) == 7 and np.shape(stats["observation.images.agentview"]["mean"]) == (
        3,
        1,
        1,
    )
    assert (root / "videos" / "observation.images.agentview" / "chunk-000" / "file-000.mp4").exists()


def test_round_trip_against_our_hdf5(tmp_path: Path) -> None:
    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot

    src = episodes()
    write_dataset(tmp_path / "demos.hdf5", src, {"env_name": "Lift"})
    hdf5 = read_dataset(tmp_path / "demos.hdf5")
    root = export_lerobot(hdf5, tmp_path / "ds", task="lift", env_args={"env_name": "Lift"})
    back, env_args = import_lerobot(root)
    assert env_args == {"env_name": "Lift"} and len(back) == 2
    for a, b in zip(hdf5, back, strict=True):
        for key in ("robot0_eef_pos", "object-state"):
            np.testing.assert_array_equal(a.obs[key], b.obs[key])
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.states, b.states)  # float64: exact replays
        np.testing.assert_array_equal(a.dones, b.dones)
        assert b.obs["agentview_image"].shape == a.obs["agentview_image"].shape
        error = np.abs(b.obs["agentview_image"].astype(float) - a.obs["agentview_image"]).mean()
        assert error < 6.0, error  # h264 is lossy, yuv420p halves the chroma: a few levels (the ramp wraps)


def test_bad_folders_are_named(tmp_path: Path) -> None:
    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot

    with pytest.raises(DatasetError, match=r"no meta/info\.json"):
        import_lerobot(tmp_path)
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", task="lift")
    info = json.loads((root / "meta" / "info.json").read_text())
    (root / "meta" / "info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    with pytest.raises(DatasetError, match="expected v3"):
        import_lerobot(root)


def test_the_data_module_trains_from_a_lerobot_folder(tmp_path: Path) -> None:
    from tests.conftest import fit_briefly
    from vla.data.datamodule import DemoDataModule
    from vla.data.lerobot_export import export_lerobot
    from vla.lit_module import VLALitModule

    root = export_lerobot(
        episodes(3, camera=False), tmp_path / "ds", task="lift", env_args={"env_name": "Lift"}
    )
    keys = ["eef_pos", "object_state"]
    dm = DemoDataModule(
        dataset_path=str(root),
        obs_keys=keys,
        horizon=4,
        num_demos=3,
        batch_size=8,
        val_fraction=0.0,
        collect=None,
    )
    dm.prepare_data()
    dm.setup()
    assert dm.spec.state_dims == {"eef_pos": 3, "object_state": 5}
    assert len(list((tmp_path / ".vla_cache").glob("ds-*.hdf5"))) == 1  # converted once
    module = VLALitModule(policy={"state_keys": keys, "horizon": 4, "head": {"hidden_dim": 16}})
    fit_briefly(module, dm, tmp_path, 1)
    assert (
        dm.dataset_paths == DemoDataModule(dataset_path=str(root), obs_keys=keys, collect=None).dataset_paths
    )


def test_stats_carry_quantiles_per_dataset_and_per_episode(tmp_path: Path) -> None:
    from vla.data.lerobot_export import export_lerobot

    eps = episodes(camera=False)
    root = export_lerobot(eps, tmp_path / "ds", task="lift")
    stats = json.loads((root / "meta" / "stats.json").read_text())["action"]
    actions = np.concatenate([e.actions for e in eps]).astype(np.float64)
    for name, q in (
        ("q01", 0.01),
        ("q50", 0.5),
        ("q99", 0.99),
    ):  # an observed value, as LeRobot's histograms give
        np.testing.assert_allclose(stats[name], np.quantile(actions, q, axis=0, method="inverted_cdf"))
    rows = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pylist()
    np.testing.assert_allclose(rows[1]["stats/action/max"], eps[1].actions.max(0), rtol=1e-6)
    assert rows[0]["stats/observation.state/count"] == [12]


def test_video_is_yuv420p_with_a_keyframe_every_two_frames(tmp_path: Path) -> None:
    """As LeRobot writes it: 4:2:0 plays in browsers, and a short GOP keeps random access cheap."""
    import re
    import subprocess

    import imageio_ffmpeg

    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_video import VIDEO_GOP

    write_dataset(tmp_path / "demos.hdf5", episodes(), {"env_name": "Lift"})
    root = export_lerobot(read_dataset(tmp_path / "demos.hdf5"), tmp_path / "ds", task="lift")
    video = root / "videos" / "observation.images.agentview" / "chunk-000" / "file-000.mp4"
    ffmpeg = imageio_ffmpeg.get_ffmpeg_exe()
    probe = subprocess.run([ffmpeg, "-i", str(video)], capture_output=True, text=True).stderr
    assert "yuv420p" in probe, probe
    keys = subprocess.run(
        [ffmpeg, "-skip_frame", "nokey", "-i", str(video), "-vf", "showinfo", "-f", "null", "-"],
        capture_output=True,
        text=True,
    ).stderr
    frames = sum(len(ep.actions) for ep in episodes())
    assert len(re.findall(r"\bn:\s*\d+", keys)) == -(-frames // VIDEO_GOP)  # 27 frames: 14 keyframes


def test_env_args_dropped_by_lerobots_tools_are_rebuilt_from_the_data(tmp_path: Path) -> None:
    """LeRobot's merge / split / delete keep only the info.json fields they know, so our `vla` block goes;
    a re-import then names the env from the episodes' task instruction instead of returning nothing."""
    import json

    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot
    from vla.envs.tasks import TASKS

    assert len({s.instruction for s in TASKS.values()}) == len(TASKS)  # an instruction names one task
    write_dataset(tmp_path / "demos.hdf5", episodes(camera=False), {"env_name": "Lift"})
    root = export_lerobot(
        read_dataset(tmp_path / "demos.hdf5"), tmp_path / "ds", task=TASKS["Lift"].instruction
    )
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    del info["vla"]  # what merge_datasets writes
    info_path.write_text(json.dumps(info))
    back, env_args = import_lerobot(root)
    assert env_args["env_name"] == "Lift" and len(back) == 2
    assert set(back[0].obs) == {"robot0_eef_pos", "object-state"}  # the keys, from the state's names
