"""robomimic's HDF5 layout: `data/demo_k/{obs/<key>, actions, rewards, dones, states}` and
`data.attrs["env_args"]` (JSON), so that robomimic users can read our demos and we can read theirs."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from vla.envs.features import canonical_name, raw_key
from vla.utils.fingerprint import array_digest, combine, dataset_fingerprint
from vla.utils.io import OutputExistsError, atomic_path

IMAGE_COMPRESSION = {"compression": "gzip", "compression_opts": 4}
ACTION_TOLERANCE = 0.05  # relative slack on the controller range: clipping noise, not garbage
PROVENANCE_ATTR = "vla_provenance"  # data.attrs: JSON of the dataset's fingerprint and what made it


class DatasetError(ValueError):
    """A dataset that cannot be used as it is; the message names the file, the demo and the field."""


@contextlib.contextmanager
def open_hdf5(path: str | Path, mode: str = "r") -> Iterator[h5py.File]:
    """h5py.File whose open and read errors name the file (h5py's own say only 'unable to open')."""
    try:
        f = h5py.File(path, mode)
    except OSError as err:
        raise DatasetError(f"{path}: not a readable HDF5 file ({_first_line(err)})") from None
    with f:
        try:
            yield f
        except (OSError, KeyError) as err:  # truncated data, a missing object
            raise DatasetError(f"{path}: {_first_line(err)}") from None


def _first_line(err: BaseException) -> str:
    text = str(err).strip().strip('"')
    return text.splitlines()[0] if text else type(err).__name__


@dataclass
class Episode:
    """One demonstration; every array has the episode length T as its first dimension."""

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    states: np.ndarray
    attrs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        length = len(self.actions)
        for name, arr in [("rewards", self.rewards), ("dones", self.dones), ("states", self.states)] + [
            (f"obs/{k}", v) for k, v in self.obs.items()
        ]:
            if len(arr) != length:
                raise ValueError(
                    f"episode field {name!r} has length {len(arr)}, expected {length} (= actions)"
                )

    def __len__(self) -> int:
        return len(self.actions)


def _stored_arrays(ep: Episode) -> dict[str, np.ndarray]:
    """An episode's arrays as the file stores them (its dtypes), by their names in the file."""
    arrays = {
        "actions": ep.actions.astype(np.float32),
        "rewards": ep.rewards.astype(np.float32),
        "dones": ep.dones.astype(np.int64),
        "states": ep.states.astype(np.float64),
    }
    return arrays | {f"obs/{k}": np.asarray(v) for k, v in ep.obs.items()}


def episode_content(ep: Episode) -> str:
    """The `episode_digest` `ep` gets once written: a copy elsewhere (an export) cites the same content."""
    return array_digest(_stored_arrays(ep))


def _write_episode(group: h5py.Group, ep: Episode) -> str:
    """Write `ep` into `group`; the digest of what was written (`episode_digest`)."""
    group.attrs["num_samples"] = len(ep)
    for key, value in ep.attrs.items():
        group.attrs[key] = value
    arrays = _stored_arrays(ep)
    group.create_group("obs")
    for name, value in arrays.items():
        if name.startswith("obs/") and value.dtype == np.uint8 and value.ndim == 4:  # images: chunk per frame
            group.create_dataset(name, data=value, chunks=(1, *value.shape[1:]), **IMAGE_COMPRESSION)
        else:
            group.create_dataset(name, data=value)
    return array_digest(arrays)


def episode_digest(group: h5py.Group) -> str:
    """The content hash of one stored episode: actions, rewards, dones, states and every observation,
    by name, with dtypes and shapes (`vla.utils.fingerprint.array_digest`); attributes are not content."""
    arrays = {name: group[name][()] for name in ("actions", "rewards", "dones", "states") if name in group}
    if "obs" in group:
        arrays |= {f"obs/{k}": group["obs"][k][()] for k in group["obs"]}
    return array_digest(arrays)


def _read_episode(group: h5py.Group, obs_keys: Sequence[str] | None = None) -> Episode:
    where = f"{group.file.filename}:{group.name}"
    for needed in ("actions", "obs"):
        if needed not in group:
            raise DatasetError(f"{where} has no '{needed}' (it has {sorted(group.keys())})")
    keys = list(group["obs"].keys()) if obs_keys is None else list(obs_keys)
    missing = [k for k in keys if k not in group["obs"]]
    if missing:
        raise DatasetError(f"{where}/obs lacks keys {missing}; it has {sorted(group['obs'].keys())}")
    try:
        actions = group["actions"][()]
        return Episode(
            obs={k: group["obs"][k][()] for k in keys},
            actions=actions,
            rewards=group["rewards"][()] if "rewards" in group else np.zeros(len(actions)),
            dones=group["dones"][()] if "dones" in group else np.zeros(len(actions)),
            states=group["states"][()] if "states" in group else np.zeros((len(actions), 0)),
            attrs=dict(group.attrs),
        )
    except (OSError, ValueError) as err:  # unreadable data, or fields of different lengths
        raise DatasetError(f"{where}: {_first_line(err)}") from None


def check_episode(ep: Episode, where: str, action_limit: float | None = None) -> None:
    """Refuse values no controller or demonstrator produces: non-finite numbers anywhere, and actions
    outside [-action_limit, action_limit] (with ACTION_TOLERANCE slack). Names the field and the step."""
    fields = {"actions": ep.actions, "rewards": ep.rewards, "states": ep.states}
    fields.update({f"obs/{k}": v for k, v in ep.obs.items()})
    for name, values in fields.items():
        values = np.asarray(values)
        if values.dtype.kind not in "fc" or values.size == 0:
            continue
        finite = np.isfinite(values).reshape(len(values), -1).all(axis=1)
        if not finite.all():
            step = int(np.argmin(finite))
            raise DatasetError(
                f"{where}/{name} has non-finite values (first at step {step} of {len(values)})"
            )
    if action_limit is not None and ep.actions.size:
        worst = np.abs(ep.actions).max(axis=-1)
        bound = action_limit * (1 + ACTION_TOLERANCE)
        if worst.max() > bound:
            step = int(np.argmax(worst > bound))
            raise DatasetError(
                f"{where}/actions leave the controller range [-{action_limit:g}, {action_limit:g}]: "
                f"|a| = {worst.max():.3g} at most, first over {bound:.3g} at step {step} of {len(worst)} "
                f"(set data.action_limit=null to skip this check for a dataset with other action units)"
            )


def write_episode_file(path: str | Path, ep: Episode) -> None:
    """One episode in its own file (a shard), written atomically: collection resumes from shards."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        _write_episode(f.create_group("episode"), ep)


def read_episode_file(path: str | Path) -> Episode:
    with open_hdf5(path) as f:
        if "episode" not in f:
            raise DatasetError(f"{path} has no 'episode' group: not an episode shard")
        return _read_episode(f["episode"])


def is_dataset_file(path: str | Path) -> bool:
    """An HDF5 file in the robomimic layout (a `data` group): what write_dataset may replace."""
    try:
        with h5py.File(path, "r") as f:
            return isinstance(f.get("data"), h5py.Group)
    except (OSError, ValueError):
        return False


def check_dataset_target(path: str | Path, overwrite: bool) -> None:
    """A dataset file replaces only a previous dataset, and only with `overwrite`."""
    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return
    if not p.is_file() or not is_dataset_file(p):
        what = (
            "a directory"
            if p.is_dir()
            else "a link"
            if p.is_symlink()
            else "a file that is not an HDF5 dataset"
        )
        raise OutputExistsError(
            f"{p} exists and is {what}: refusing to replace it with a dataset. Choose another path, or move "
            "it away yourself."
        )
    if not overwrite:
        raise OutputExistsError(
            f"{p} already holds a dataset ({p.stat().st_size} bytes): pass overwrite=true (--overwrite) to "
            "replace it, or choose another path"
        )


def write_dataset(
    path: str | Path,
    episodes: Iterable[Episode],
    env_args: dict,
    valid_fraction: float = 0.0,
    overwrite: bool = False,
    provenance: dict | None = None,
) -> int:
    """Write a robomimic-layout file atomically; returns the number of demos written. An existing file is
    replaced only when it is a dataset and `overwrite` is set (`check_dataset_target`). With `provenance`
    ({config, code, ...}: what made the episodes), data.attrs[PROVENANCE_ATTR] records it with the
    episodes' digests and the dataset's fingerprint (`provenance_record`)."""
    check_dataset_target(path, overwrite)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(env_args)
        names, digests, total = [], [], 0
        for i, ep in enumerate(episodes):
            name = f"demo_{i}"
            digests.append(_write_episode(data.create_group(name), ep))
            names.append(name)
            total += len(ep)
        data.attrs["total"] = total
        if provenance is not None:
            data.attrs[PROVENANCE_ATTR] = json.dumps(provenance_record(digests, provenance))
        n_valid = round(len(names) * valid_fraction)
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array(names[n_valid:], dtype="S"))
        mask.create_dataset("valid", data=np.array(names[:n_valid], dtype="S"))
    return len(names)


def provenance_record(digests: list[str], made_by: dict) -> dict:
    """What data.attrs[PROVENANCE_ATTR] holds: `made_by` (config, code, ...), the episodes' digests in
    order, their combined content hash and the fingerprint over content, config and code."""
    content = combine(digests)
    config, code = made_by.get("config") or {}, made_by.get("code") or {}
    fingerprint = dataset_fingerprint(content, config, code)
    return {**made_by, "fingerprint": fingerprint, "content": content, "episodes": digests}


def read_provenance(path: str | Path) -> dict | None:
    """The dataset's recorded provenance (`write_dataset(provenance=...)`); None for a file without one
    (written before fingerprints existed, or by another tool)."""
    with open_hdf5(path) as f:
        if "data" not in f:
            raise DatasetError(f"{path} has no 'data' group: not a robomimic-format file")
        text = f["data"].attrs.get(PROVENANCE_ATTR)
    if text is None:
        return None
    try:
        record = json.loads(text)
    except ValueError as err:
        raise DatasetError(f"{path}: data.attrs['{PROVENANCE_ATTR}'] is not JSON ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("fingerprint"), str):
        raise DatasetError(f"{path}: data.attrs['{PROVENANCE_ATTR}'] must be a mapping with a 'fingerprint'")
    return record


def content_digests(path: str | Path) -> list[str]:
    """Every demo's `episode_digest`, recomputed from the file in robomimic's order: a recorded
    fingerprint checked against the bytes, or the content of a file that records none."""
    with open_hdf5(path) as f:
        return [episode_digest(f["data"][name]) for name in demo_names(f)]


def cite_dataset(path: str | Path, task: str | None = None, demos_used: int | None = None) -> dict:
    """What a checkpoint's record cites of a dataset it trained on: its file name, task, fingerprint,
    content hash and episodes' digests, and what made it; for a file that records no provenance the content
    is recomputed from its bytes and the fingerprint is None (nothing says which code or config made it)."""
    record = read_provenance(path)
    cited = {"task": task, "name": Path(path).name, "demos_used": demos_used}
    if record is None:
        digests = content_digests(path)
        return {**cited, "fingerprint": None, "content": combine(digests), "episodes": digests}
    keys = ("fingerprint", "content", "episodes", "config", "code")
    return {**cited, **{k: record.get(k) for k in keys}}


def demo_names(f: h5py.File) -> list[str]:
    """Demo groups sorted by index (robomimic's order), not lexicographically."""
    if "data" not in f:
        raise DatasetError(f"{f.filename} has no 'data' group: not a robomimic-format file")
    return sorted(f["data"].keys(), key=lambda n: int(n.split("_")[-1]) if n.split("_")[-1].isdigit() else n)


def read_env_args(path: str | Path) -> dict:
    with open_hdf5(path) as f:
        if "data" not in f or "env_args" not in f["data"].attrs:
            raise DatasetError(f"{path} has no data.attrs['env_args']: not a robomimic-format file")
        return json.loads(f["data"].attrs["env_args"])


def read_dataset(
    path: str | Path,
    obs_keys: Sequence[str] | None = None,
    limit: int | None = None,
    action_limit: float | None = None,
) -> list[Episode]:
    """The first `limit` demos, each checked (`check_episode`): bad data fails here, naming file, demo and
    field, before a normalizer or a strategy's calibration meets it."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"dataset {path} does not exist; collect it with scripts/collect_demos.py")
    with open_hdf5(path) as f:
        episodes = []
        for name in demo_names(f)[:limit]:
            episode = _read_episode(f["data"][name], obs_keys)
            check_episode(episode, f"{path}:data/{name}", action_limit)
            episodes.append(episode)
        return episodes


def read_features(
    path: str | Path,
    features: Sequence[str] | None = None,
    limit: int | None = None,
    action_limit: float | None = None,
) -> list[Episode]:
    """`read_dataset` for a policy: the file's raw keys (`robot0_eef_pos`) read for the canonical features
    it names (`eef_pos`, vla.envs.features) and the episodes' observations under canonical names; None
    reads every key. Files are never rewritten: they keep robomimic's keys."""
    raw = None if features is None else [raw_key(k) for k in features]
    episodes = read_dataset(path, raw, limit, action_limit)
    for ep in episodes:
        ep.obs = {canonical_name(k): v for k, v in ep.obs.items()}
    return episodes


def count_demos(path: str | Path) -> int:
    """Demos in a robomimic-format file; 0 when the file does not exist."""
    if not Path(path).exists():
        return 0
    with open_hdf5(path) as f:
        return len(f["data"].keys()) if "data" in f else 0
