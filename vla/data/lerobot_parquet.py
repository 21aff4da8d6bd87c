"""A LeRobotDataset v3.0's parquet files read as arrays, never Python lists: the data rows (each numeric
feature's width the one info.json declares, no ragged or null rows, floats finite, rows in `index` order)
and the episodes index (row ranges in order, inside the data, not overlapping)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vla.data.hdf5 import DatasetError
from vla.data.lerobot_format import SIM_STATE, declared_width, inside

if TYPE_CHECKING:
    import pyarrow as pa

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


# --- data rows ------------------------------------------------------------------------------------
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
    return _renamed(columns), cells, len(index)


def _renamed(columns: dict) -> dict:
    """Columns under today's names and shapes: sim_state where older exports wrote it inside
    `observation.*`, reward and done as one value a row."""
    if SIM_STATE not in columns and "observation.sim_state" in columns:  # exports before it moved
        columns[SIM_STATE] = columns.pop("observation.sim_state")
    for name in ("next.reward", "next.done"):  # one value a row
        if name in columns:
            columns[name] = columns[name][:, 0]
    return columns


def _joined(arrays: list[np.ndarray]) -> np.ndarray:
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


# --- the episodes index -----------------------------------------------------------------------------
def _episode_fields(cameras: list[str]) -> list[str]:
    """The columns of meta/episodes this importer reads (not the per-episode stats)."""
    fields = ["episode_index", "dataset_from_index", "dataset_to_index", "tasks"]
    for cam in cameras:
        fields += [
            f"videos/{cam}/{k}" for k in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
        ]
    return fields


def _file_rows(path: Path, cameras: Sequence[str], before: int, total: int) -> list[dict]:
    """One meta/episodes file's rows, each with the file and episode it came from (`where`)."""
    table = read_parquet(path, _episode_fields(list(cameras)))
    if before + table.num_rows > total:  # each episode has a row of data at least
        raise DatasetError(f"{path}: more episodes than the {total} data rows")
    rows = []
    for row in table.to_pylist():
        index = row.get("episode_index")
        if not (isinstance(index, int) and index >= 0):
            raise DatasetError(f"{path}: 'episode_index' is {index!r}, expected an integer >= 0")
        rows.append(row | {"where": f"{path} episode {index}"})
    return rows


def _check_ranges(rows: list[dict], total: int) -> None:
    """Each episode's data rows in order, non-empty, after the previous episode's and inside the data."""
    end = 0
    for row in rows:
        lo, hi = row.get("dataset_from_index"), row.get("dataset_to_index")
        if not (isinstance(lo, int) and isinstance(hi, int) and end <= lo < hi <= total):
            raise DatasetError(
                f"{row['where']}: rows [{lo}, {hi}) must be in order, non-empty, not overlapping the previous "
                f"episode (which ends at {end}) and within the {total} data rows"
            )
        end = hi


def episode_rows(root: Path, total: int, cameras: Sequence[str] = ()) -> list[dict]:
    """Every episode's row (with the file it came from, `where`), in order, ranges checked."""
    files = parquet_files(root, "meta/episodes")
    if not files:
        raise DatasetError(f"{root}: no meta/episodes/chunk-*/file-*.parquet: no episode boundaries")
    rows: list[dict] = []
    for f in files:
        rows += _file_rows(f, cameras, len(rows), total)
    rows.sort(key=lambda r: r["episode_index"])
    _check_ranges(rows, total)
    return rows
