"""On-disk cache of frozen-encoder features: every dataset frame is encoded once, shared across runs.

Because the encoder is frozen, its VL tokens for a frame never change: `FeatureCache.get_or_build`
encodes every frame of every episode once (batched, with a progress bar) and stores, per episode,
`tokens [T_i, T, C]` and `mask [T_i, T]` as `.npy` files that later runs memory-map.

Key: sha256 of (cache format version, `encoder.spec()`, dataset fingerprint, instructions). The
dataset fingerprint of an HDF5 file is its size and mtime plus, per demo, its name, length, the
shapes/dtypes of the camera datasets and a hash of their first and last frames; of in-memory
episodes, a hash of all their camera frames. Any change of encoder config, weights (local folders),
data or instructions gives another key, hence a rebuild; the entry it replaces (same dataset path and
encoder spec, other fingerprint) is deleted.

Layout: `<cache_dir>/<kind>-<key[:24]>/{meta.json, 00000_tokens.npy, 00000_mask.npy, ...}`. An entry is
built under a temporary sibling name and published with one `os.replace`, so a reader never sees a
half-written entry; meta.json is written last inside it. Tokens are stored as float16 for a float16
encoder and float32 otherwise (bfloat16 has no numpy dtype, and LLM activations can overflow float16).

Files and in-memory episodes hold the simulator's camera keys (`agentview_image`), as collected: the cache
reads them for the canonical features an encoder names (`image.agentview`, vla.envs.features), and the
fingerprints, like `encoder.spec()`, name the raw keys, so entries made before cameras were features hold.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm.auto import tqdm

from vla.data.hdf5 import Episode, demo_names, open_hdf5
from vla.envs.features import raw_key
from vla.models.encoders.base import FrozenEncoder
from vla.utils.io import OutputExistsError

CACHE_VERSION = 1
META = "meta.json"

FrameSource = Callable[[int, int], dict[str, np.ndarray]]  # (start, stop) -> {camera: [n, H, W, 3] uint8}


@dataclass
class EpisodeFeatures:
    tokens: np.ndarray  # [T_i, T, C] float16/float32 (memory-mapped, read-only)
    mask: np.ndarray  # [T_i, T] bool, True = valid token

    def __len__(self) -> int:
        return len(self.tokens)


@dataclass
class CachedFeatures(Sequence):
    """The features of every episode, in dataset order (a sequence of `EpisodeFeatures`)."""

    episodes: list[EpisodeFeatures]
    source_ids: np.ndarray  # [T] int64 (see vla.models.encoders.base); a VLM episode with fewer tokens
    # T_i < T (prompts are padded per episode) uses source_ids[:T_i]
    key: str
    path: Path
    hit: bool  # True when read from the cache, False when just built
    meta: dict[str, Any]

    def __len__(self) -> int:
        return len(self.episodes)

    def __getitem__(self, index):  # type: ignore[override]
        return self.episodes[index]


def _sha(payload: Any) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _check_cameras(obs: Mapping[str, Any], cameras: Sequence[str], where: str) -> None:
    for key in cameras:
        if key not in obs:
            raise ValueError(
                f"{where} lacks camera key {key!r} (the encoder reads {list(cameras)}); it has {sorted(obs)}"
            )
        shape = tuple(obs[key].shape)
        if len(shape) != 4 or shape[-1] != 3 or obs[key].dtype != np.uint8:
            raise ValueError(
                f"{where}/{key} has shape {shape}, dtype {obs[key].dtype}; expected [T, H, W, 3] uint8"
            )


def hdf5_fingerprint(path: str | os.PathLike, cameras: Sequence[str]) -> dict[str, Any]:
    """Size + mtime of the file and, per demo, name, length, camera shapes and first/last frame hash."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"dataset {path} does not exist")
    stat = path.stat()
    demos = []
    with open_hdf5(path) as f:
        for name in demo_names(f):
            obs = f["data"][name]["obs"]
            _check_cameras(obs, cameras, f"{path}:data/{name}/obs")
            digest = hashlib.sha256()
            for key in cameras:
                data = obs[key]
                if len(data):
                    digest.update(np.ascontiguousarray(data[0]).tobytes())
                    digest.update(np.ascontiguousarray(data[-1]).tobytes())
            demos.append(
                [
                    name,
                    len(f["data"][name]["actions"]),
                    [list(obs[k].shape) for k in cameras],
                    digest.hexdigest(),
                ]
            )
    return {
        "kind": "hdf5",
        "size": stat.st_size,
        "mtime_ns": stat.st_mtime_ns,
        "demos": _sha(demos),
        "num_demos": len(demos),
    }


def episodes_fingerprint(episodes: Sequence[Episode], cameras: Sequence[str]) -> dict[str, Any]:
    """A hash of every camera frame of in-memory episodes (no file to stat)."""
    digest = hashlib.sha256()
    for i, ep in enumerate(episodes):
        _check_cameras(ep.obs, cameras, f"episode {i} obs")
        for key in cameras:
            arr = np.ascontiguousarray(ep.obs[key])
            digest.update(f"{i}/{key}/{arr.shape}".encode())
            digest.update(arr.tobytes())
    return {"kind": "episodes", "frames": digest.hexdigest(), "num_demos": len(episodes)}


@contextlib.contextmanager
def _hdf5_sources(path: Path, cameras: Sequence[str]) -> Iterator[list[tuple[int, FrameSource]]]:
    """Per demo: (length, read(start, stop)); frames are read lazily, a batch at a time, from the file's raw
    keys, under the encoder's names `cameras`."""
    with open_hdf5(path) as f:
        sources = []
        for name in demo_names(f):
            obs = f["data"][name]["obs"]
            sources.append(
                (
                    len(f["data"][name]["actions"]),
                    lambda s, e, obs=obs: {k: obs[raw_key(k)][s:e] for k in cameras},
                )
            )
        yield sources


def _episode_sources(episodes: Sequence[Episode], cameras: Sequence[str]) -> list[tuple[int, FrameSource]]:
    return [(len(ep), lambda s, e, ep=ep: {k: ep.obs[raw_key(k)][s:e] for k in cameras}) for ep in episodes]


class FeatureCache:
    """`get_or_build(encoder, dataset_path | episodes, instructions)` -> `CachedFeatures`; `last_hit`
    tells whether the last call was served from disk."""

    def __init__(self, cache_dir: str | os.PathLike, progress: bool = True) -> None:
        self.cache_dir = Path(cache_dir)
        self.progress = progress
        self.last_hit: bool | None = None
        self.last_path: Path | None = None

    # --- keys -----------------------------------------------------------------------------------
    @staticmethod
    def _instructions(instructions: str | Sequence[str], num_episodes: int) -> list[str]:
        if isinstance(instructions, str):
            return [instructions] * num_episodes
        instructions = [str(s) for s in instructions]
        if len(instructions) != num_episodes:
            raise ValueError(
                f"{len(instructions)} instructions for {num_episodes} episodes: give one per episode or one str"
            )
        return instructions

    def _identity(
        self,
        encoder: FrozenEncoder,
        dataset_path: str | os.PathLike | None,
        episodes: Sequence[Episode] | None,
        instructions: str | Sequence[str],
    ) -> dict[str, Any]:
        cameras = [raw_key(k) for k in encoder.camera_keys]  # what files and collections hold
        if dataset_path is not None:
            data = hdf5_fingerprint(dataset_path, cameras)
            if episodes is not None:
                if len(episodes) != data["num_demos"]:
                    raise ValueError(
                        f"{len(episodes)} episodes given for {dataset_path}, which has {data['num_demos']} demos"
                    )
                for i, ep in enumerate(episodes):
                    _check_cameras(ep.obs, cameras, f"episode {i} obs")
        elif episodes is not None:
            data = episodes_fingerprint(episodes, cameras)
        else:
            raise ValueError("FeatureCache needs dataset_path or episodes")
        return {
            "cache_version": CACHE_VERSION,
            "encoder": encoder.spec(),
            "data": data,
            "instructions": self._instructions(instructions, data["num_demos"]),
            "dataset_path": str(Path(dataset_path).resolve()) if dataset_path is not None else None,
        }

    @staticmethod
    def _key(identity: dict[str, Any]) -> str:
        return _sha({k: v for k, v in identity.items() if k != "dataset_path"})

    def entry_path(self, encoder: FrozenEncoder, key: str) -> Path:
        return self.cache_dir / f"{encoder.kind}-{key[:24]}"

    # --- read / build -----------------------------------------------------------------------------
    def get_or_build(
        self,
        encoder: FrozenEncoder,
        dataset_path: str | os.PathLike | None = None,
        instructions: str | Sequence[str] = "",
        *,
        episodes: Sequence[Episode] | None = None,
        batch_size: int = 64,
    ) -> CachedFeatures:
        """Features of every episode of `dataset_path` (robomimic HDF5, demos in index order) or of the
        in-memory `episodes` (if both are given, `episodes` must be that file's demos, in order, and
        the file's fingerprint is the key). `instructions`: one str for all episodes or one per episode."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        identity = self._identity(encoder, dataset_path, episodes, instructions)
        key = self._key(identity)
        path = self.entry_path(encoder, key)
        hit = self._is_valid(path, key)
        if not hit:
            self._build(encoder, path, key, identity, dataset_path, episodes, batch_size)
            self._prune_stale(identity, key)
        self.last_hit, self.last_path = hit, path
        return self._load(path, key, hit)

    @staticmethod
    def _is_valid(path: Path, key: str) -> bool:
        try:
            return json.loads((path / META).read_text())["key"] == key
        except (OSError, ValueError, KeyError):
            return False

    def _load(self, path: Path, key: str, hit: bool) -> CachedFeatures:
        meta = json.loads((path / META).read_text())
        episodes = [
            EpisodeFeatures(
                np.load(path / f"{i:05d}_tokens.npy", mmap_mode="r"),
                np.load(path / f"{i:05d}_mask.npy", mmap_mode="r"),
            )
            for i in range(meta["num_episodes"])
        ]
        return CachedFeatures(episodes, np.asarray(meta["source_ids"], dtype=np.int64), key, path, hit, meta)

    def _build(
        self,
        encoder: FrozenEncoder,
        path: Path,
        key: str,
        identity: dict[str, Any],
        dataset_path: str | os.PathLike | None,
        episodes: Sequence[Episode] | None,
        batch_size: int,
    ) -> None:
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        tmp = self.cache_dir / f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
        try:
            with contextlib.ExitStack() as stack:
                if episodes is not None:
                    sources = _episode_sources(episodes, encoder.camera_keys)
                else:
                    assert dataset_path is not None
                    sources = stack.enter_context(_hdf5_sources(Path(dataset_path), encoder.camera_keys))
                source_ids = self._encode_all(encoder, sources, identity["instructions"], tmp, batch_size)
            meta = {
                "key": key,
                **identity,
                "num_episodes": len(sources),
                "lengths": [n for n, _ in sources],
                "source_ids": source_ids,
                "storage_dtype": self._storage_dtype(encoder).name,
            }
            (tmp / META).write_text(json.dumps(meta, indent=1, sort_keys=True))
            try:
                os.replace(tmp, path)  # atomic publish of the whole entry
            except OSError:
                if not self._is_valid(path, key):  # not a concurrent builder's finished entry
                    if not (path / META).is_file():  # and not a cache entry at all: never ours to delete
                        raise OutputExistsError(
                            f"{path} exists and is not a feature-cache entry (no {META}): refusing to "
                            "replace it; move it away or choose another data.cache_dir"
                        ) from None
                    shutil.rmtree(path, ignore_errors=True)  # a stale entry of ours
                    os.replace(tmp, path)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    @staticmethod
    def _storage_dtype(encoder: FrozenEncoder) -> np.dtype:
        return np.dtype(np.float16 if encoder.dtype == torch.float16 else np.float32)

    def _encode_all(
        self,
        encoder: FrozenEncoder,
        sources: list[tuple[int, FrameSource]],
        instructions: list[str],
        out_dir: Path,
        batch_size: int,
    ) -> list[int]:
        dtype = self._storage_dtype(encoder)
        source_ids: list[int] | None = None
        total = sum(n for n, _ in sources)
        with tqdm(
            total=total, desc=f"encoding frames ({encoder.kind})", unit="frame", disable=not self.progress
        ) as bar:
            for i, ((length, read), instruction) in enumerate(zip(sources, instructions, strict=True)):
                tokens = mask = None
                for start in range(0, length, batch_size):
                    stop = min(start + batch_size, length)
                    frames = {
                        k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in read(start, stop).items()
                    }
                    out = encoder(frames, [instruction] * (stop - start))
                    ids = out.source_ids.cpu().tolist()
                    if tokens is None:
                        shape = (length, *out.tokens.shape[1:])
                        tokens = np.lib.format.open_memmap(
                            out_dir / f"{i:05d}_tokens.npy", "w+", dtype, shape
                        )
                        mask = np.lib.format.open_memmap(
                            out_dir / f"{i:05d}_mask.npy", "w+", np.bool_, shape[:2]
                        )
                    if tuple(out.tokens.shape[1:]) != tokens.shape[1:]:
                        raise ValueError(
                            f"episode {i}: token shape {tuple(out.tokens.shape[1:])} at frame {start} differs from "
                            f"{tokens.shape[1:]}; an episode's frames must give a fixed number of tokens"
                        )
                    tokens[start:stop] = out.tokens.float().cpu().numpy().astype(dtype)
                    mask[start:stop] = out.mask.cpu().numpy()
                    source_ids = source_ids if source_ids is not None and len(source_ids) >= len(ids) else ids
                    bar.update(stop - start)
                if tokens is None:  # an empty episode
                    np.save(out_dir / f"{i:05d}_tokens.npy", np.zeros((0, 0, encoder.out_dim), dtype))
                    np.save(out_dir / f"{i:05d}_mask.npy", np.zeros((0, 0), np.bool_))
                else:
                    tokens.flush()
                    mask.flush()
                    del tokens, mask
        return source_ids or []

    def _prune_stale(self, identity: dict[str, Any], key: str) -> None:
        """Delete entries for the same dataset path, encoder and instructions whose data fingerprint is outdated."""
        if identity["dataset_path"] is None or not self.cache_dir.is_dir():
            return
        for entry in self.cache_dir.iterdir():
            if entry.name.startswith("."):
                continue
            try:
                meta = json.loads((entry / META).read_text())
            except (OSError, ValueError):
                continue
            if (
                meta.get("key") != key
                and meta.get("dataset_path") == identity["dataset_path"]
                and meta.get("encoder") == identity["encoder"]
                and meta.get("instructions") == identity["instructions"]
            ):
                shutil.rmtree(entry, ignore_errors=True)
