"""A hostile LeRobot folder is refused with an error that names the file and the field, never imported
wrong, never a raw traceback, never gigabytes: issue #37's rows 13-18 and 23 (each case misread, blew up
or crashed before)."""

from __future__ import annotations

import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from tests.data.test_lerobot import episodes
from tests.data.test_lerobot_import import info_of, rows_path, set_info, set_rows
from vla.data import lerobot_import
from vla.data.hdf5 import DatasetError
from vla.data.lerobot_export import export_lerobot
from vla.data.lerobot_import import import_lerobot

pq = pytest.importorskip("pyarrow.parquet")
pa = pytest.importorskip("pyarrow")

CAM = "observation.images.agentview"


def data_path(root: Path) -> Path:
    return root / "data" / "chunk-000" / "file-000.parquet"


def video_path(root: Path, file_index: int = 0) -> Path:
    return root / "videos" / CAM / "chunk-000" / f"file-{file_index:03d}.mp4"


def with_camera(tmp_path: Path) -> Path:
    return export_lerobot(episodes(), tmp_path / "ds", "lift")


def without_camera(tmp_path: Path) -> Path:
    return export_lerobot(episodes(camera=False), tmp_path / "ds", "lift")


def set_row_fields(root: Path, episode: int, **fields) -> None:
    rows = pq.read_table(rows_path(root)).to_pylist()
    rows[episode] |= {f"videos/{CAM}/{k}": v for k, v in fields.items()}
    set_rows(root, rows)


def set_column(root: Path, name: str, values: pa.Array) -> None:
    table = pq.read_table(data_path(root))
    pq.write_table(table.set_column(table.column_names.index(name), name, values), data_path(root))


def fixed(values: np.ndarray) -> pa.Array:
    return pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])


def write_video(path: Path, frames: np.ndarray, fps: int = 20) -> None:
    import imageio.v2 as imageio

    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1, pixelformat="yuv420p") as w:
        for frame in frames:
            w.append_data(frame)


# --- row 13: video.fps and timestamps ------------------------------------------------------------------
@pytest.mark.parametrize("video_fps", [0, 1e-9, 30, "20"])
def test_a_video_fps_other_than_the_datasets_is_refused(tmp_path: Path, video_fps) -> None:
    root = with_camera(tmp_path)
    info = info_of(root)
    info["features"][CAM]["info"]["video.fps"] = video_fps
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match=rf"info\.json: {CAM} 'video\.fps' is .*expected .*20"):
        import_lerobot(root)


@pytest.mark.parametrize("from_timestamp", [-0.01, -0.6, math.nan, math.inf, 99.0])
def test_a_from_timestamp_outside_the_video_is_refused(tmp_path: Path, from_timestamp: float) -> None:
    root = with_camera(tmp_path)
    set_row_fields(root, 1, from_timestamp=from_timestamp, to_timestamp=from_timestamp + 0.75)
    with pytest.raises(
        DatasetError, match=rf"episode 1: 'videos/{CAM}/from_timestamp' (is|{from_timestamp})"
    ):
        import_lerobot(root)


def test_a_to_timestamp_that_spans_other_than_the_episode_is_refused(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    set_row_fields(root, 0, to_timestamp=0.9)  # 18 frames at 20 Hz for 12 rows
    with pytest.raises(
        DatasetError, match=r"episode 0: .*\[0\.0, 0\.9\) spans 18 frames at 20 fps, .*12 rows"
    ):
        import_lerobot(root)


def test_an_episode_in_the_middle_of_its_video_gets_its_own_frames(tmp_path: Path) -> None:
    """Decoding from the episode's own timestamp (a seek), not from the file's start: each frame is one
    flat grey level, 9 levels from the next, so a frame early or late is off by 9."""
    eps, start = episodes(3), 0
    for ep in eps:
        levels = (np.arange(start, start + len(ep)) * 9 % 250).astype(np.uint8)
        ep.obs["agentview_image"] = np.broadcast_to(levels[:, None, None, None], (len(ep), 32, 32, 3)).copy()
        start += len(ep)
    back, _ = import_lerobot(export_lerobot(eps, tmp_path / "ds", "lift"))
    for ours, theirs in zip(eps, back, strict=True):
        error = np.abs(theirs.obs["agentview_image"].astype(float) - ours.obs["agentview_image"]).max()
        assert error < 3, error
        assert theirs.obs["agentview_image"].flags.writeable


# --- row 14: widths and finite values ------------------------------------------------------------------
def test_an_action_narrower_than_info_json_says_is_refused(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    actions = np.asarray(pq.read_table(data_path(root)).column("action").to_pylist(), np.float32)
    set_column(root, "action", fixed(actions[:, :3]))
    with pytest.raises(
        DatasetError, match=r"file-000\.parquet: 'action' has 3 columns, info\.json says \[7\]"
    ):
        import_lerobot(root)


@pytest.mark.parametrize(("column", "bad"), [("action", math.nan), ("observation.state", math.inf)])
def test_non_finite_values_are_refused(tmp_path: Path, column: str, bad: float) -> None:
    root = without_camera(tmp_path)
    values = np.asarray(pq.read_table(data_path(root)).column(column).to_pylist(), np.float32)
    values[5, 2] = bad
    set_column(root, column, fixed(values))
    with pytest.raises(DatasetError, match=rf"file-000\.parquet: '{column}' row 5 holds {bad}"):
        import_lerobot(root)


def test_an_undeclared_reward_width_is_refused(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    rewards = np.zeros((27, 2), np.float32)
    set_column(root, "next.reward", fixed(rewards))
    with pytest.raises(DatasetError, match=r"'next\.reward' has 2 columns, info\.json says \[1\]"):
        import_lerobot(root)


def test_a_null_action_is_refused(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    rows = pq.read_table(data_path(root)).column("action").to_pylist()
    rows[4] = None  # parquet keeps a null only in a variable-length list column
    set_column(root, "action", pa.array(rows, pa.list_(pa.float32())))
    with pytest.raises(DatasetError, match=r"file-000\.parquet: 'action' has 1 empty \(null\) rows"):
        import_lerobot(root)


# --- row 15 and 23: path templates and indices ---------------------------------------------------------
@pytest.mark.parametrize("spec", ["0300d", "07d", "0300000000d"])
def test_a_template_width_past_the_bound_is_refused(tmp_path: Path, spec: str) -> None:
    root = with_camera(tmp_path)
    set_info(
        root, video_path=f"videos/{{video_key}}/chunk-{{chunk_index:03d}}/file-{{file_index:{spec}}}.mp4"
    )
    with pytest.raises(DatasetError, match=rf"format spec '{spec}'.*at most 6 digits"):
        import_lerobot(root)


def test_a_six_digit_template_width_reads(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    set_info(root, video_path="videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:06d}.mp4")
    video_path(root).rename(video_path(root).with_name("file-000000.mp4"))
    assert len(import_lerobot(root)[0]) == 2


@pytest.mark.parametrize(("field", "value"), [("file_index", -1), ("chunk_index", -3), ("file_index", 10**7)])
def test_a_negative_or_huge_video_index_is_refused(tmp_path: Path, field: str, value: int) -> None:
    root = with_camera(tmp_path)
    set_row_fields(root, 1, **{field: value})
    with pytest.raises(DatasetError, match=rf"episode 1: 'videos/{CAM}/{field}' is {value}, expected"):
        import_lerobot(root)


def test_a_missing_video_file_is_named(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    set_row_fields(root, 1, file_index=1, from_timestamp=0.0, to_timestamp=0.75)
    with pytest.raises(
        DatasetError, match=r"episode 1: no video file .*file-001\.mp4 \(videos/.*/file_index 1\)"
    ):
        import_lerobot(root)


# --- row 16: frames of the wrong shape, frames per episode ---------------------------------------------
def test_video_frames_of_another_shape_are_refused(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    write_video(video_path(root), np.full((27, 64, 48, 3), 100, np.uint8))
    with pytest.raises(DatasetError, match=r"file-000\.mp4: frames are 64x48, info\.json's .* says 32x32"):
        import_lerobot(root)


def test_a_video_stream_at_another_rate_is_refused(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    write_video(video_path(root), np.full((60, 32, 32, 3), 100, np.uint8), fps=40)
    with pytest.raises(DatasetError, match=r"file-000\.mp4: the video runs at 40\.0 fps, the dataset at 20"):
        import_lerobot(root)


def test_a_video_file_that_is_no_video_is_named(tmp_path: Path) -> None:
    root = with_camera(tmp_path)
    video_path(root).write_bytes(b"\x00" * 4096)
    with pytest.raises(DatasetError, match=r"file-000\.mp4: not a readable video"):
        import_lerobot(root)


def test_image_cells_of_another_shape_are_refused(tmp_path: Path) -> None:
    import imageio.v3 as iio

    root = without_camera(tmp_path)
    table = pq.read_table(data_path(root))
    cell = {"bytes": iio.imwrite("<bytes>", np.zeros((16, 8, 3), np.uint8), extension=".png"), "path": None}
    pq.write_table(table.append_column("observation.images.wrist", pa.array([cell] * 27)), data_path(root))
    info = info_of(root)
    info["features"]["observation.images.wrist"] = {"dtype": "image", "shape": [8, 8, 3], "names": None}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(
        DatasetError, match=r"'observation\.images\.wrist' row 0 is 16x8, info\.json says 8x8"
    ):
        import_lerobot(root)


def test_only_the_episodes_frames_are_decoded(tmp_path: Path) -> None:
    """A video far longer than its episodes: the import keeps (and allocates) one episode's frames at a
    time, not the whole file (600 frames of 64x64 would be 7.4 MB)."""
    root = with_camera(tmp_path)
    write_video(video_path(root), np.full((600, 64, 64, 3), 90, np.uint8))
    info = info_of(root)
    info["features"][CAM]["shape"] = [64, 64, 3]
    (root / "meta" / "info.json").write_text(json.dumps(info))
    import_lerobot(root, limit=1)  # imports and caches warmed up outside the measurement
    tracemalloc.start()
    try:
        back, _ = import_lerobot(root)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert back[1].obs["agentview_image"].shape == (15, 64, 64, 3)
    assert peak < 3_000_000, peak  # the 27 frames kept are 0.33 MB


def test_an_episode_past_the_frame_bound_is_refused(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(lerobot_import, "MAX_EPISODE_FRAMES", 14, raising=False)
    root = with_camera(tmp_path)
    with pytest.raises(DatasetError, match=r"episode 1: 15 rows, .*at most 14 frames per episode"):
        import_lerobot(root)


# --- row 17: columns as arrays -------------------------------------------------------------------------
def test_a_long_parquet_is_read_as_arrays_not_python_lists(tmp_path: Path) -> None:
    """100k rows: Python lists of every value (to_pylist) take several times the arrays' bytes; arrays
    from arrow take about the size of what is returned."""
    root = without_camera(tmp_path)
    n, rng = 100_000, np.random.default_rng(0)
    data = pa.table(
        {
            "observation.state": fixed(rng.normal(size=(n, 8)).astype(np.float32)),
            "sim_state": fixed(rng.normal(size=(n, 9))),
            "action": fixed(rng.normal(size=(n, 7)).astype(np.float32)),
            "next.reward": np.zeros(n, np.float32),
            "next.done": np.zeros(n, bool),
            "index": np.arange(n, dtype=np.int64),
        }
    )
    pq.write_table(data, data_path(root))
    rows = pq.read_table(rows_path(root)).to_pylist()
    rows[0] |= {"dataset_from_index": 0, "dataset_to_index": n // 2}
    rows[1] |= {"dataset_from_index": n // 2, "dataset_to_index": n}
    set_rows(root, rows)
    tracemalloc.start()
    try:
        back, _ = import_lerobot(root)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    kept = sum(
        a.nbytes for ep in back for a in (*ep.obs.values(), ep.actions, ep.rewards, ep.dones, ep.states)
    )
    assert sum(len(ep) for ep in back) == n
    assert peak < 2 * kept, (peak, kept)


# --- row 18: links out of the folder -------------------------------------------------------------------
@pytest.mark.parametrize("which", ["data", "episodes"])
def test_a_parquet_linked_outside_the_folder_is_refused(tmp_path: Path, which: str) -> None:
    root = without_camera(tmp_path)
    inside = data_path(root) if which == "data" else rows_path(root)
    outside = tmp_path / "elsewhere.parquet"
    inside.rename(outside)
    inside.symlink_to(outside)
    with pytest.raises(DatasetError, match=rf"{inside.name}: a link to .*elsewhere\.parquet, outside"):
        import_lerobot(root)


def test_a_link_inside_the_folder_reads(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    moved = root / "data" / "stored.parquet"
    data_path(root).rename(moved)
    data_path(root).symlink_to(moved)
    assert len(import_lerobot(root)[0]) == 2


# --- row 23: ragged rows and unreadable files ----------------------------------------------------------
def test_ragged_state_rows_are_refused(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    rows = pq.read_table(data_path(root)).column("observation.state").to_pylist()
    rows[3] = rows[3][:5]
    set_column(root, "observation.state", pa.array(rows, pa.list_(pa.float32())))
    with pytest.raises(DatasetError, match=r"'observation\.state' row 3 has 5 values, row 0 has 8"):
        import_lerobot(root)


def test_a_data_file_that_is_not_parquet_is_named(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    data_path(root).write_bytes(b"not parquet at all")
    with pytest.raises(DatasetError, match=r"file-000\.parquet: not a readable parquet file"):
        import_lerobot(root)


def test_a_text_column_where_numbers_belong_is_refused(tmp_path: Path) -> None:
    root = without_camera(tmp_path)
    set_column(root, "next.reward", pa.array(["high"] * 27))
    with pytest.raises(DatasetError, match=r"'next\.reward' holds string, expected numbers"):
        import_lerobot(root)
