"""LightningDataModule over robomimic-format demonstrations; collects them first when asked."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from vla.data.chunks import ChunkDataset, collate_batch
from vla.data.collect import CollectConfig, collect_demos
from vla.data.hdf5 import Episode, count_demos, read_features
from vla.envs.config import for_task
from vla.envs.features import refuse_raw
from vla.types import DataSpec
from vla.utils.config import build_dataclass
from vla.utils.pylogger import get_logger

log = get_logger(__name__)


@dataclass
class DataConfig:
    dataset_path: str = "data/demos/Lift.hdf5"
    # low-dim features the policy reads, canonical (vla.envs.features); the file's raw keys are read for them
    obs_keys: list[str] = field(default_factory=list)
    horizon: int = 16
    num_demos: int = 50  # demos used; collected first when the file has fewer and `collect` is set
    val_fraction: float = 0.1  # split by episode
    batch_size: int = 256
    num_workers: int = 0
    seed: int = 0
    collect: CollectConfig | None = None
    tasks: list[str] | None = None  # several tasks: dataset_path is a pattern with {task}, num_demos per task
    feature_cache_dir: str | None = "data/feature_cache"  # frozen-encoder features; null = encode on the fly
    augment: dict | None = None  # GR00T-style image augmentation (AugmentConfig fields); on-the-fly only
    action_limit: float | None = (
        1.0  # demos' actions must lie in [-limit, limit] (OSC input); null: unchecked
    )

    def __post_init__(self) -> None:
        if self.collect is not None:
            self.collect = build_dataclass(CollectConfig, self.collect, "data.collect")
        self.obs_keys = list(self.obs_keys)
        refuse_raw(self.obs_keys, "data.obs_keys")
        if self.tasks is not None:
            self.tasks = list(self.tasks)
            if not self.tasks or "{task}" not in self.dataset_path:
                raise ValueError(
                    f"data.tasks={self.tasks} needs a non-empty list and a data.dataset_path with '{{task}}', "
                    f"got {self.dataset_path!r}"
                )
        if self.num_demos < 1:
            raise ValueError(f"data.num_demos must be >= 1, got {self.num_demos}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"data.val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.batch_size < 1:
            raise ValueError(f"data.batch_size must be >= 1, got {self.batch_size}")
        if self.action_limit is not None and self.action_limit <= 0:
            raise ValueError(f"data.action_limit must be > 0 or null, got {self.action_limit}")
        if self.augment is not None:
            from vla.data.augment import AugmentConfig

            self.augment = build_dataclass(AugmentConfig, self.augment, "data.augment")
            if self.feature_cache_dir:
                raise ValueError(
                    "data.augment needs frames encoded on the fly: set data.feature_cache_dir=null "
                    "(cached features are of unaugmented frames)"
                )


@dataclass
class ModelInputs:
    spec: DataSpec
    states: torch.Tensor  # [M, state_dim] training states, the keys concatenated in order
    actions: torch.Tensor  # [K, D] training actions (real steps only)
    chunks: torch.Tensor  # [C, H, D] raw training chunks that do not run past an episode end


class DemoDataModule(L.LightningDataModule):
    def __init__(self, cfg: DataConfig | None = None, **kwargs) -> None:
        super().__init__()
        self.cfg = cfg if cfg is not None else build_dataclass(DataConfig, kwargs, "data")
        self.train_set: ChunkDataset | None = None
        self.val_set: ChunkDataset | None = None
        self.spec: DataSpec | None = None
        self.encoder = None
        self.cache_hit: bool | None = None

    @property
    def dataset_paths(self) -> list[tuple[str | None, str]]:
        """(task, path) of every dataset: one, or one per task of `data.tasks`. A LeRobotDataset folder
        stands for the HDF5 file it converts to (vla.data.lerobot_import.as_hdf5, once)."""
        from vla.data.lerobot_import import as_hdf5, is_lerobot_dir

        if self.cfg.tasks is None:
            pairs = [(None, self.cfg.dataset_path)]
        else:
            pairs = [(task, self.cfg.dataset_path.format(task=task)) for task in self.cfg.tasks]
        return [(task, str(as_hdf5(p)) if is_lerobot_dir(p) else p) for task, p in pairs]

    def prepare_data(self) -> None:
        cfg = self.cfg
        for task, path in self.dataset_paths:
            if count_demos(path) >= cfg.num_demos:
                continue
            if cfg.collect is None:
                raise FileNotFoundError(
                    f"{path} has fewer than data.num_demos={cfg.num_demos} demos and data.collect is "
                    f"not set; collect them with scripts/collect_demos.py"
                )
            collect = dataclasses.replace(cfg.collect, num_demos=cfg.num_demos, out_path=path)
            if task is not None:
                collect = dataclasses.replace(collect, env=for_task(collect.env, task, "data.tasks"))
            result = collect_demos(collect)
            log.info(
                f"collected {result.num_demos} demos ({result.num_failed} failed attempts, "
                f"mean length {result.mean_length:.0f} steps) -> {result.path}"
            )

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        cfg = self.cfg
        episodes, sources = [], []
        for _, path in self.dataset_paths:  # the files' raw keys, read under canonical feature names
            found = read_features(path, cfg.obs_keys or None, cfg.num_demos, cfg.action_limit)
            if len(found) < cfg.num_demos:
                raise ValueError(f"{path} holds {len(found)} demos, data.num_demos={cfg.num_demos}")
            episodes += found
            sources += [path] * len(found)
        keys = cfg.obs_keys or [k for k, v in episodes[0].obs.items() if v.ndim == 2]
        # tasks differ in object-state width: every key is zero-padded to its widest (the policy does the same)
        dims = {k: max(int(ep.obs[k].shape[-1]) for ep in episodes) for k in keys}
        for ep in episodes:
            for k in keys:
                ep.obs[k] = pad_last(ep.obs[k], dims[k])
        self.spec = DataSpec(dims, int(episodes[0].actions.shape[-1]))
        self._episodes, self._sources, self._keys = episodes, sources, keys
        self._build_sets()

    def attach_encoder(self, encoder) -> None:
        """Feed the policy's frozen encoder: cached features when a cache dir is set, else raw frames."""
        self.encoder = encoder
        self._build_sets()

    def _build_sets(self) -> None:
        cfg, episodes = self.cfg, self._episodes
        instructions = [episode_instruction(src, ep) for src, ep in zip(self._sources, episodes, strict=True)]
        image_keys, features = [], None
        if self.encoder is not None:
            if cfg.feature_cache_dir:
                from vla.data.feature_cache import FeatureCache

                cache = FeatureCache(cfg.feature_cache_dir)
                features, hits = [], []
                for _, path in self.dataset_paths:
                    found = list(cache.get_or_build(self.encoder, path, dataset_instructions(path)))
                    features += found[: self._sources.count(path)]
                    hits.append(cache.last_hit)
                self.cache_hit = all(hits)
            else:
                image_keys = list(self.encoder.camera_keys)  # canonical; the file's raw keys are read
                images = [
                    img
                    for _, path in self.dataset_paths
                    for img in read_features(path, image_keys, limit=cfg.num_demos)
                ]
                for ep, img in zip(episodes, images, strict=True):
                    ep.obs.update(img.obs)
        train_idx, val_idx = split_indices(len(episodes), cfg.val_fraction, cfg.seed)

        augment = None
        if cfg.augment is not None and image_keys:
            from vla.data.augment import ImageAugment

            augment = ImageAugment(cfg.augment)

        def subset(idx: list[int], train: bool = False) -> ChunkDataset:
            return ChunkDataset(
                [episodes[i] for i in idx],
                self._keys,
                cfg.horizon,
                [instructions[i] for i in idx],
                image_keys,
                None if features is None else [features[i] for i in idx],
                augment if train else None,
            )

        self.train_set = subset(train_idx, train=True)
        self.val_set = subset(val_idx) if val_idx else None

    def model_inputs(self, encoder=None) -> ModelInputs:
        """What a model takes from the data, in one call: the spec and the training statistics. A frozen
        `encoder` is fed from now on (cached features when a cache dir is set, else raw frames)."""
        self.setup()
        if encoder is not None:
            self.attach_encoder(encoder)
        train = self.train_set
        full = train.masks.all(dim=1)  # chunks that do not run past the episode end
        return ModelInputs(
            spec=self.spec,
            states=torch.cat([train.obs[k] for k in train.obs_keys], dim=-1),
            actions=train.actions[train.masks],
            chunks=train.actions[full],
        )

    def train_dataloader(self) -> DataLoader:
        sampler = EpochSeededSampler(len(self.train_set), self.cfg.seed)
        return DataLoader(
            self.train_set,
            batch_size=self.cfg.batch_size,
            sampler=sampler,
            num_workers=self.cfg.num_workers,
            collate_fn=collate_batch,
        )

    def val_dataloader(self) -> DataLoader:
        if self.val_set is None:
            return []
        return DataLoader(
            self.val_set,
            batch_size=self.cfg.batch_size,
            num_workers=self.cfg.num_workers,
            collate_fn=collate_batch,
        )


class EpochSeededSampler(torch.utils.data.Sampler):
    """A shuffle that is a function of (seed, epoch) alone, so a run resumed at epoch k sees the same
    batches as one that never stopped (Lightning calls `set_epoch` before each epoch)."""

    def __init__(self, size: int, seed: int) -> None:
        self.size, self.seed, self.epoch = size, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):
        gen = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
        return iter(torch.randperm(self.size, generator=gen).tolist())

    def __len__(self) -> int:
        return self.size


def pad_last(array: np.ndarray, width: int) -> np.ndarray:
    """Zero-pad the last dim to `width` (a task with a narrower object state among wider ones)."""
    missing = width - array.shape[-1]
    return array if missing == 0 else np.pad(array, [(0, 0)] * (array.ndim - 1) + [(0, missing)])


def split_indices(num_episodes: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Split by episode (never by frame: neighbouring frames of one demo are near-duplicates)."""
    order = np.random.default_rng(seed).permutation(num_episodes)
    n_val = round(num_episodes * val_fraction)
    if val_fraction > 0 and num_episodes > 1:
        n_val = min(max(n_val, 1), num_episodes - 1)  # keep validation (and its rollouts) alive
    return sorted(order[n_val:].tolist()), sorted(order[:n_val].tolist())


def episode_instruction(dataset_path: str, episode: Episode) -> str:
    """The demo's own instruction (multi-task files), else the task's, from the file's env name."""
    if "instruction" in episode.attrs:
        value = episode.attrs["instruction"]
        return value.decode() if isinstance(value, bytes) else str(value)
    return _task_instruction(dataset_path)


def _task_instruction(dataset_path: str) -> str:
    from vla.data.hdf5 import read_env_args
    from vla.envs.tasks import TASKS

    name = read_env_args(dataset_path).get("env_name", "")
    return TASKS[name].instruction if name in TASKS else ""


def dataset_instructions(dataset_path: str) -> list[str]:
    """One instruction per demo of the whole file, in index order (the feature cache encodes them all)."""
    from vla.data.hdf5 import demo_names, open_hdf5

    default = _task_instruction(dataset_path)
    with open_hdf5(dataset_path) as f:
        out = []
        for name in demo_names(f):
            value = f["data"][name].attrs.get("instruction", default)
            out.append(value.decode() if isinstance(value, bytes) else str(value))
    return out
