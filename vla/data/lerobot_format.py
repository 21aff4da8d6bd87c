"""The LeRobotDataset v3.0 layout that the export writes and the import reads: file paths and their
templates, feature names, and the checks of info.json both sides rely on.

    meta/info.json                                   codebase_version v3.0, fps, features, path templates
    meta/stats.json                                  per feature: min, max, mean, std, count
    meta/tasks.parquet                               task strings (the index) -> task_index
    meta/episodes/chunk-000/file-000.parquet         one row per episode: length, row range, video spans
    data/chunk-000/file-000.parquet                  one row per frame
    videos/observation.images.<cam>/chunk-000/file-000.mp4   every episode of a camera, back to back
"""

from __future__ import annotations

import json
import math
import re
import string
from pathlib import Path
from typing import Any

from vla.data.hdf5 import DatasetError

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
IMAGE_SUFFIX = "_image"
CAMERA_PREFIX = "observation.images."
SIM_STATE = "sim_state"  # not observation.*: LeRobot treats every observation.* key as a policy input

TEMPLATE_FIELDS = {"video_key", "chunk_index", "file_index"}
MAX_FORMAT_WIDTH = 6  # digits of a path template's `{file_index:0Nd}` (LeRobot writes 03d): no 300 MB names
MAX_INDEX = 10**MAX_FORMAT_WIDTH - 1  # a chunk or file index that such a width can write
FORMAT_SPEC = re.compile(r"0?(\d*)d?")


def camera_feature(key: str) -> str:
    """LeRobot's feature name of one of our camera keys (`agentview_image` -> observation.images.agentview)."""
    return f"{CAMERA_PREFIX}{key.removesuffix(IMAGE_SUFFIX)}"


def camera_key(feature: str) -> str:
    """Our camera key of a LeRobot camera feature: the inverse of camera_feature."""
    return f"{feature.removeprefix(CAMERA_PREFIX)}{IMAGE_SUFFIX}"


def is_count(value: Any) -> bool:
    """A positive integer (a bool is none): what a shape's entries must be."""
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


def need(mapping: dict, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    """`mapping[key]`, refused when missing or not of `kind` (a bool passes for no number)."""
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
    """meta/info.json as an object, checked for what every reader needs: v3, features, a positive fps."""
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
    _check_features(need(info, "features", str(path), dict), path)
    fps = need(info, "fps", str(path), (int, float))
    if not fps > 0 or not math.isfinite(fps):
        raise DatasetError(f"{path}: fps is {fps}, expected a positive rate")
    return info


def _check_features(features: dict, path: Path) -> None:
    """The features every import reads are there, and each feature is an object."""
    for key in ("observation.state", "action"):
        if key not in features:
            raise DatasetError(f"{path}: features has no {key!r} (it has {sorted(features)})")
    for key, feature in features.items():
        if not isinstance(feature, dict):
            raise DatasetError(f"{path}: features[{key!r}] is {feature!r}, expected an object")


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


def declared_width(features: dict, name: str, where: str) -> int:
    """The width info.json declares for a 1-D feature (a scalar's shape is [1] or [])."""
    shape = features[name].get("shape")
    if shape is None and name not in ("observation.state", "action"):
        return 1
    if not (isinstance(shape, list) and len(shape) <= 1 and all(is_count(s) for s in shape)):
        raise DatasetError(f"{where}: features[{name!r}] shape is {shape!r}, expected [width]")
    return shape[0] if shape else 1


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
