"""Action-chunk samples: from every step t, the next H actions, padded past the episode end."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from vla.data.hdf5 import Episode


class ChunkDataset(Dataset):
    """Item t of episode e: obs_t (low-dim keys, and camera frames + instruction or cached VL tokens),
    actions[t:t+H] and a mask of real (unpadded) steps.

    Past the end the last action is repeated (the robot holds still) and masked out of the loss.
    """

    def __init__(
        self,
        episodes: Sequence[Episode],
        obs_keys: Sequence[str],
        horizon: int,
        instructions: Sequence[str] | None = None,
        image_keys: Sequence[str] = (),
        features: Sequence | None = None,
        augment=None,
    ) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.obs_keys, self.horizon, self.image_keys = list(obs_keys), horizon, list(image_keys)
        cat = lambda key: np.concatenate([e.obs[key] for e in episodes])  # noqa: E731
        self.obs = {k: torch.from_numpy(cat(k).astype(np.float32)) for k in self.obs_keys}
        self.images = {k: torch.from_numpy(cat(k)) for k in self.image_keys}
        lengths = [len(e) for e in episodes]
        self.frame_episode = np.repeat(np.arange(len(episodes)), lengths)
        self.frame_step = np.concatenate([np.arange(n) for n in lengths]) if lengths else np.zeros(0, int)
        self.instructions = list(instructions) if instructions is not None else None
        self.features = features
        self.augment = augment  # applied to camera frames per item (training only)
        self.max_tokens = max((f.tokens.shape[1] for f in features), default=0) if features else 0
        chunks, masks = [], []
        for ep in episodes:
            length = len(ep)
            idx = np.arange(length)[:, None] + np.arange(horizon)[None]
            masks.append(idx < length)
            chunks.append(ep.actions[np.minimum(idx, length - 1)])
        self.actions = torch.from_numpy(np.concatenate(chunks).astype(np.float32))
        self.masks = torch.from_numpy(np.concatenate(masks))

    def __len__(self) -> int:
        return len(self.actions)

    def __getitem__(self, i: int) -> dict:
        obs = {k: v[i] for k, v in self.obs.items()}
        obs.update({k: self.augment(v[i]) if self.augment else v[i] for k, v in self.images.items()})
        ep = int(self.frame_episode[i])
        if self.instructions is not None:
            obs["instruction"] = self.instructions[ep]
        if self.features is not None:  # cached frozen tokens, padded to one length across episodes
            tokens, mask = self._tokens(np.array([ep]), self.frame_step[[i]])
            obs["vl_tokens"], obs["vl_mask"] = tokens[0], mask[0]
        return {"obs": obs, "actions": self.actions[i], "action_mask": self.masks[i]}

    def __getitems__(self, indices: Sequence[int]) -> dict:
        """A whole batch, as `default_collate([self[i] for i in indices])` gives it, gathered with one index
        per array instead of one dict per row (torch's DataLoader calls this when a dataset has it; pair it
        with `collate_batch`). Augmented frames still go row by row, each its own draw."""
        if self.augment is not None and self.images:
            return default_collate([self[i] for i in indices])
        rows = np.asarray(indices, dtype=np.int64)
        idx = torch.from_numpy(rows)
        obs = {k: v[idx] for k, v in self.obs.items()}
        obs.update({k: v[idx] for k, v in self.images.items()})
        episodes = self.frame_episode[rows]
        if self.instructions is not None:
            obs["instruction"] = [self.instructions[e] for e in episodes]
        if self.features is not None:
            obs["vl_tokens"], obs["vl_mask"] = self._tokens(episodes, self.frame_step[rows])
        return {"obs": obs, "actions": self.actions[idx], "action_mask": self.masks[idx]}

    def _tokens(self, episodes: np.ndarray, steps: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """The cached tokens of these (episode, step) rows, zero-padded to the longest episode's count."""
        channels = self.features[int(episodes[0])].tokens.shape[-1]
        tokens = np.zeros((len(episodes), self.max_tokens, channels), dtype=np.float32)
        mask = np.zeros((len(episodes), self.max_tokens), dtype=bool)
        for ep in np.unique(episodes):
            where = np.flatnonzero(episodes == ep)
            feats = self.features[int(ep)]
            count = feats.tokens.shape[1]
            tokens[where, :count] = feats.tokens[steps[where]]
            mask[where, :count] = feats.mask[steps[where]]
        return torch.from_numpy(tokens), torch.from_numpy(mask)


def collate_batch(data):
    """The DataLoader's collate for a ChunkDataset: its batches come whole from `__getitems__`."""
    return data if isinstance(data, dict) else default_collate(data)
