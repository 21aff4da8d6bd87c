"""A tiny random-weight vision-language encoder for tests and CPU demos. NOT PRETRAINED."""

from __future__ import annotations

import logging
from typing import Any

import torch
from torch import Tensor, nn

from vla.models.encoders.base import (
    EncoderConfig,
    EncoderOutput,
    FrozenEncoder,
    check_select_layer,
    hidden_layer,
)
from vla.models.encoders.preprocess import ImageTransform

log = logging.getLogger(__name__)

TEXT_VOCAB = 257  # UTF-8 bytes + 1; id 0 is padding


def byte_tokenize(instructions: list[str], max_tokens: int) -> tuple[Tensor, Tensor]:
    """UTF-8 bytes + 1, truncated / right-padded with 0 to `max_tokens`: (ids [B, L], mask [B, L])."""
    ids = torch.zeros(len(instructions), max_tokens, dtype=torch.long)
    for row, text in enumerate(instructions):
        data = list(text.encode("utf-8"))[:max_tokens]
        ids[row, : len(data)] = torch.tensor(data, dtype=torch.long) + 1
    return ids, ids != 0


class TinyEncoder(FrozenEncoder):
    """Random weights under a fixed seed: its vision (and text) features are NOT pretrained.

    A conv patch embedding per camera (shared weights, a learned camera embedding) and a byte-level
    text embedding feed `tiny_layers` joint transformer layers, like a miniature VLM whose image and
    text tokens mix; `select_layer` picks a hidden state (0 = embeddings, None = final norm output).
    The weights depend only on the config (`seed`), so features are reproducible and cacheable. It
    exists to exercise the pipeline on a CPU in seconds; it says nothing about what a pretrained
    encoder would give, and building it logs a warning saying so.
    """

    kind = "tiny"

    def __init__(self, cfg: EncoderConfig) -> None:
        super().__init__(cfg)
        log.warning(
            "TinyEncoder has random weights (seed %d): its vision features are NOT pretrained; use it for "
            "tests and CPU demos only",
            cfg.seed,
        )
        size, patch, dim = cfg.image_size or 32, cfg.patch_size, cfg.tiny_dim
        check_select_layer(cfg.select_layer, cfg.tiny_layers, "the tiny encoder")
        self.transform = ImageTransform((size, size), (0.5, 0.5, 0.5), (0.5, 0.5, 0.5), "bilinear")
        self.num_patches = (size // patch) ** 2
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.patch_embed = nn.Conv2d(3, dim, kernel_size=patch, stride=patch)
            self.vision_pos = nn.Parameter(torch.randn(1, self.num_patches, dim) * 0.02)
            self.camera_embed = nn.Parameter(torch.randn(len(cfg.camera_keys), dim) * 0.02)
            self.text_embed = nn.Embedding(TEXT_VOCAB, dim, padding_idx=0)
            self.text_pos = nn.Parameter(torch.randn(1, cfg.max_text_tokens, dim) * 0.02)
            self.layers = nn.ModuleList(
                nn.TransformerEncoderLayer(
                    dim,
                    nhead=2,
                    dim_feedforward=2 * dim,
                    dropout=cfg.dropout,
                    batch_first=True,
                    norm_first=True,
                )
                for _ in range(cfg.tiny_layers)
            )
            self.norm = nn.LayerNorm(dim)
        self.to(cfg.torch_dtype)
        self._freeze()

    def _encode(self, frames: list[Tensor], instructions: list[str]) -> EncoderOutput:
        device, batch = self.device, len(instructions)
        pixels = torch.cat([self.transform(f) for f in frames]).to(self.dtype)
        patches = self.patch_embed(pixels).flatten(2).transpose(1, 2) + self.vision_pos  # [ncam*B, N, D]
        vision = [p + self.camera_embed[i] for i, p in enumerate(patches.split(batch))]
        ids, text_mask = byte_tokenize(instructions, self.cfg.max_text_tokens)
        ids, text_mask = ids.to(device), text_mask.to(device)
        text = self.text_embed(ids) + self.text_pos
        x = torch.cat([*vision, text], dim=1)
        mask = torch.cat(
            [torch.ones(batch, self.num_patches * len(frames), dtype=torch.bool, device=device), text_mask], 1
        )
        hidden_states = [x]
        for layer in self.layers:
            x = layer(x, src_key_padding_mask=~mask)
            hidden_states.append(x)
        if self.cfg.select_layer is None:
            tokens = self.norm(x)
        else:
            tokens = hidden_layer(hidden_states, self.cfg.select_layer, "the tiny encoder")
        source_ids = torch.cat(
            [
                torch.arange(len(frames), device=device).repeat_interleave(self.num_patches),
                torch.full((self.cfg.max_text_tokens,), len(frames), device=device),
            ]
        )
        return EncoderOutput(tokens, mask, source_ids)

    @property
    def out_dim(self) -> int:
        return self.cfg.tiny_dim

    @property
    def image_size(self) -> tuple[int, int]:
        return self.transform.size

    def _spec_extra(self) -> dict[str, Any]:
        cfg = self.cfg
        return {
            "pretrained": False,
            "seed": cfg.seed,
            "tiny_dim": cfg.tiny_dim,
            "tiny_layers": cfg.tiny_layers,
            "patch_size": cfg.patch_size,
            "preprocess": self.transform.spec(),
        }
