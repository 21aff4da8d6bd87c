"""Action-chunk samples: from every step t, the next H actions, padded past the episode end."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from vla.data.hdf5 import Episode


class ChunkDataset(Dataset):
    """Item t of episode e: obs_t (the given keys), actions[t:t+H] and a mask of real (unpadded) steps.

    Past the end the last action is repeated (the robot holds still) and masked out of the loss.
    """

    def __init__(self, episodes: Sequence[Episode], obs_keys: Sequence[str], horizon: int) -> None:
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.obs_keys, self.horizon = list(obs_keys), horizon
        self.obs = {
            k: torch.from_numpy(np.concatenate([e.obs[k] for e in episodes]).astype(np.float32))
            for k in self.obs_keys
        }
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
        return {
            "obs": {k: v[i] for k, v in self.obs.items()},
            "actions": self.actions[i],
            "action_mask": self.masks[i],
        }
