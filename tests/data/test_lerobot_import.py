"""The LeRobot importer never misreads: every video file an episode names, fps checked, the name layouts
LeRobot writes, image cameras, paths only from the documented template fields and inside the folder,
ranges validated, and errors that name the file and the field. Each case failed (or misread) before."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.data.test_lerobot import episodes
from vla.data.hdf5 import DatasetError
from vla.data.lerobot_export import export_lerobot
from vla.data.lerobot_import import import_lerobot

pq = pytest.importorskip("pyarrow.parquet")
pa = pytest.importorskip("pyarrow")


def info_of(root: Path) -> dict:
    return json.loads((root / "meta" / "info.json").read_text())


def set_info(root: Path, **changes) -> None:
    (root / "meta" / "info.json").write_text(json.dumps({**info_of(root), **changes}))


def rows_path(root: Path) -> Path:
    return root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"


def set_rows(root: Path, rows: list[dict]) -> None:
    pq.write_table(pa.Table.from_pylist(rows), rows_path(root))


def test_an_episode_in_a_second_video_file_gets_its_own_frames(tmp_path: Path) -> None:
    eps = episodes(2)
    eps[1].obs["agentview_image"] = 255 - eps[1].obs["agentview_image"]  # another episode's frames differ
    one = export_lerobot(eps[:1], tmp_path / "one", "lift")
    two = export_lerobot(eps[1:], tmp_path / "two", "lift")
    both = export_lerobot(eps, tmp_path / "both", "lift", overwrite=False)
    cam = "observation.images.agentview"
    video = both / "videos" / cam / "chunk-000"
    shutil.copyfile(one / "videos" / cam / "chunk-000" / "file-000.mp4", video / "file-000.mp4")
    shutil.copyfile(two / "videos" / cam / "chunk-000" / "file-000.mp4", video / "file-001.mp4")
    rows = pq.read_table(rows_path(both)).to_pylist()
    rows[1] |= {f"videos/{cam}/file_index": 1, f"videos/{cam}/from_timestamp": 0.0}
    rows[1] |= {f"videos/{cam}/to_timestamp": len(eps[1].actions) / 20}
    set_rows(both, rows)
    back, _ = import_lerobot(both)
    for ours, theirs in zip(eps, back, strict=True):
        error = np.abs(theirs.obs["agentview_image"].astype(float) - ours.obs["agentview_image"]).mean()
        assert error < 6.0, error  # lossy yuv420p H.264: a few levels
    n = len(eps[0].actions)
    wrong = np.abs(back[1].obs["agentview_image"][:n].astype(float) - eps[0].obs["agentview_image"]).mean()
    assert wrong > 50, wrong  # episode 0's frames would be far off: the check bites


def test_another_fps_is_refused_not_trained_at_20_hz(tmp_path: Path) -> None:
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", "lift", fps=30)
    with pytest.raises(DatasetError, match=r"info\.json: fps is 30, but this data is used at 20 Hz"):
        import_lerobot(root)
    assert len(import_lerobot(root, fps=30)[0]) == 2
    set_info(root, fps="fast")
    with pytest.raises(DatasetError, match=r"info\.json: 'fps' is 'fast'"):
        import_lerobot(root)
    info = info_of(root)
    del info["fps"]
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match=r"info\.json: no 'fps' field"):
        import_lerobot(root)


def _names(root: Path, names) -> None:
    info = info_of(root)
    info["features"]["observation.state"]["names"] = names
    (root / "meta" / "info.json").write_text(json.dumps(info))


def test_name_layouts_and_widths(tmp_path: Path) -> None:
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", "lift")
    names = info_of(root)["features"]["observation.state"]["names"]
    info = info_of(root)
    info.pop("vla")
    (root / "meta" / "info.json").write_text(json.dumps(info))
    _names(root, {"motors": names})  # LeRobot's dict layout
    assert import_lerobot(root)[0][0].obs["object-state"].shape[1] == 5
    _names(root, names[3:5] + names[:3] + names[5:])  # interleaved: a key's columns apart
    with pytest.raises(DatasetError, match=r"columns of state key .* are not contiguous"):
        import_lerobot(root)
    _names(root, names + ["extra.0"] * 11)
    with pytest.raises(DatasetError, match=r"observation.state has 8 columns but 19 names"):
        import_lerobot(root)


@pytest.mark.parametrize(
    ("template", "match"),
    [
        ("../outside/secret.mp4", r"outside the dataset folder"),
        ("/etc/secret.mp4", r"outside the dataset folder"),
        ("videos/{video_key.__class__.__mro__}.mp4", r"uses \{video_key.__class__.__mro__\}"),
        ("videos/{other}.mp4", r"uses \{other\}"),
    ],
)
def test_video_paths_come_from_the_template_fields_inside_the_folder(
    tmp_path: Path, template: str, match: str
) -> None:
    root = export_lerobot(episodes(), tmp_path / "ds", "lift")
    set_info(root, video_path=template)
    with pytest.raises(DatasetError, match=match):
        import_lerobot(root)


@pytest.mark.parametrize(
    "bounds", [[(-1, 12), (12, 27)], [(12, 0), (12, 27)], [(0, 12), (12, 99)], [(0, 14), (12, 27)]]
)
def test_bad_row_ranges_are_refused(tmp_path: Path, bounds: list[tuple[int, int]]) -> None:
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", "lift")
    rows = pq.read_table(rows_path(root)).to_pylist()
    for row, (lo, hi) in zip(rows, bounds, strict=True):
        row |= {"dataset_from_index": lo, "dataset_to_index": hi}
    set_rows(root, rows)
    with pytest.raises(
        DatasetError,
        match=r"meta/episodes/chunk-000/file-000\.parquet episode \d: rows \[.*\) must be in order",
    ):
        import_lerobot(root)


def test_no_episode_table_is_an_error_not_zero_episodes(tmp_path: Path) -> None:
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", "lift")
    shutil.rmtree(root / "meta" / "episodes")
    with pytest.raises(DatasetError, match=r"no meta/episodes/.*no episode boundaries"):
        import_lerobot(root)


def test_image_cameras_load(tmp_path: Path) -> None:
    import imageio.v3 as iio

    eps = episodes(camera=False)
    root = export_lerobot(eps, tmp_path / "ds", "lift")
    data_path = root / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(data_path)
    frames = [np.full((8, 8, 3), i, np.uint8) for i in range(table.num_rows)]
    cells = [{"bytes": iio.imwrite("<bytes>", f, extension=".png"), "path": None} for f in frames]
    pq.write_table(table.append_column("observation.images.wrist", pa.array(cells)), data_path)
    info = info_of(root)
    info["features"]["observation.images.wrist"] = {"dtype": "image", "shape": [8, 8, 3], "names": None}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    back, _ = import_lerobot(root)
    assert back[1].obs["wrist_image"].shape == (15, 8, 8, 3) and back[1].obs["wrist_image"][0, 0, 0, 0] == 12


def test_a_broken_info_json_is_named(tmp_path: Path) -> None:
    root = export_lerobot(episodes(camera=False), tmp_path / "ds", "lift")
    (root / "meta" / "info.json").write_text('{"codebase_version": "v3.0", ')
    with pytest.raises(DatasetError, match=r"info\.json: not JSON"):
        import_lerobot(root)
