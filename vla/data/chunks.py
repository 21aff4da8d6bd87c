"""Action-chunk samples: from every step t, the next H actions, padded past the episode end."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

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
            feats, t = self.features[ep], int(self.frame_step[i])
            tokens = torch.from_numpy(np.asarray(feats.tokens[t], dtype=np.float32))
            mask = torch.from_numpy(np.asarray(feats.mask[t], dtype=bool))
            pad = self.max_tokens - tokens.shape[0]
            obs["vl_tokens"] = torch.nn.functional.pad(tokens, (0, 0, 0, pad))
            obs["vl_mask"] = torch.nn.functional.pad(mask, (0, pad))
        return {"obs": obs, "actions": self.actions[i], "action_mask": self.masks[i]}
