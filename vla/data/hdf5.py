"""robomimic's HDF5 layout: `data/demo_k/{obs/<key>, actions, rewards, dones, states}` and
`data.attrs["env_args"]` (JSON), so that robomimic users can read our demos and we can read theirs."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from vla.utils.io import atomic_path

IMAGE_COMPRESSION = {"compression": "gzip", "compression_opts": 4}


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


def _write_episode(group: h5py.Group, ep: Episode) -> None:
    group.attrs["num_samples"] = len(ep)
    for key, value in ep.attrs.items():
        group.attrs[key] = value
    group.create_dataset("actions", data=ep.actions.astype(np.float32))
    group.create_dataset("rewards", data=ep.rewards.astype(np.float32))
    group.create_dataset("dones", data=ep.dones.astype(np.int64))
    group.create_dataset("states", data=ep.states.astype(np.float64))
    obs = group.create_group("obs")
    for key, value in ep.obs.items():
        if value.dtype == np.uint8 and value.ndim == 4:  # images [T, H, W, C]: chunk per frame
            obs.create_dataset(key, data=value, chunks=(1, *value.shape[1:]), **IMAGE_COMPRESSION)
        else:
            obs.create_dataset(key, data=value)


def _read_episode(group: h5py.Group, obs_keys: Sequence[str] | None = None) -> Episode:
    keys = list(group["obs"].keys()) if obs_keys is None else list(obs_keys)
    missing = [k for k in keys if k not in group["obs"]]
    if missing:
        raise ValueError(
            f"{group.file.filename}:{group.name}/obs lacks keys {missing}; it has {sorted(group['obs'].keys())}"
        )
    return Episode(
        obs={k: group["obs"][k][()] for k in keys},
        actions=group["actions"][()],
        rewards=group["rewards"][()] if "rewards" in group else np.zeros(len(group["actions"])),
        dones=group["dones"][()] if "dones" in group else np.zeros(len(group["actions"])),
        states=group["states"][()] if "states" in group else np.zeros((len(group["actions"]), 0)),
        attrs=dict(group.attrs),
    )


def write_episode_file(path: str | Path, ep: Episode) -> None:
    """One episode in its own file (a shard), written atomically: collection resumes from shards."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        _write_episode(f.create_group("episode"), ep)


def read_episode_file(path: str | Path) -> Episode:
    with h5py.File(path, "r") as f:
        return _read_episode(f["episode"])


def write_dataset(
    path: str | Path, episodes: Iterable[Episode], env_args: dict, valid_fraction: float = 0.0
) -> int:
    """Write a robomimic-layout file atomically; returns the number of demos written."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(env_args)
        names, total = [], 0
        for i, ep in enumerate(episodes):
            name = f"demo_{i}"
            _write_episode(data.create_group(name), ep)
            names.append(name)
            total += len(ep)
        data.attrs["total"] = total
        n_valid = round(len(names) * valid_fraction)
        mask = f.create_group("mask")
        mask.create_dataset("train", data=np.array(names[n_valid:], dtype="S"))
        mask.create_dataset("valid", data=np.array(names[:n_valid], dtype="S"))
    return len(names)


def demo_names(f: h5py.File) -> list[str]:
    """Demo groups sorted by index (robomimic's order), not lexicographically."""
    if "data" not in f:
        raise ValueError(f"{f.filename} has no 'data' group: not a robomimic-format file")
    return sorted(f["data"].keys(), key=lambda n: int(n.split("_")[-1]) if n.split("_")[-1].isdigit() else n)


def read_env_args(path: str | Path) -> dict:
    with h5py.File(path, "r") as f:
        if "data" not in f or "env_args" not in f["data"].attrs:
            raise ValueError(f"{path} has no data.attrs['env_args']: not a robomimic-format file")
        return json.loads(f["data"].attrs["env_args"])


def read_dataset(
    path: str | Path, obs_keys: Sequence[str] | None = None, limit: int | None = None
) -> list[Episode]:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"dataset {path} does not exist; collect it with scripts/collect_demos.py")
    with h5py.File(path, "r") as f:
        names = demo_names(f)[:limit]
        return [_read_episode(f["data"][n], obs_keys) for n in names]
