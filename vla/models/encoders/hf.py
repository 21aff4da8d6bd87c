"""Frozen `transformers` encoders loaded with `from_pretrained(hub id or local folder)`.

Two families:

- dual towers (SigLIP, SigLIP2, CLIP): per camera, the vision tower's last hidden state (patch
  tokens); then the text tower's hidden states (`select_layer`, default its final output) of the
  instruction padded to `max_text_tokens`; concatenated along T. If the towers' widths differ, the
  narrower stream is zero-padded on the channel dim (see `concat_streams`).
- single VLMs (PaliGemma, SmolVLM/Idefics3, Eagle-like with `trust_remote_code`): all cameras and the
  instruction go through the model's own processor (its chat template when it has one, else the
  processor's image-token prompt), and the tokens are the language model's hidden states of
  `select_layer` over the whole sequence, image and text tokens mixed, as GR00T N1.5 reads layer 12
  of Eagle. The mask is the processor's attention mask (padding to the batch's longest prompt).
"""

from __future__ import annotations

import hashlib
import inspect
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import torch
from torch import Tensor

from vla.models.encoders.base import (
    EncoderConfig,
    EncoderOutput,
    FrozenEncoder,
    check_select_layer,
    concat_streams,
    hidden_layer,
)
from vla.models.encoders.preprocess import ImageTransform, from_hf_image_processor, hf_size
from vla.utils.trust import trust_remote_code

log = logging.getLogger(__name__)
T = TypeVar("T")

DUAL_TOWER_TYPES = ("siglip", "siglip2", "clip", "chinese_clip", "metaclip_2")
_WEIGHT_SUFFIXES = (".safetensors", ".bin", ".pt", ".pth", ".ckpt", ".gguf")


def load_pretrained(loader: Callable[..., T], name: str, what: str, **kwargs: Any) -> T:
    """`loader(name, **kwargs)`; a hub id that cannot be reached fails fast with a ValueError naming it
    and suggesting a local folder (transformers raises OSError for unreachable or unknown ids).

    `trust_remote_code` is false unless the caller passes the value `vla.utils.trust` decided (never
    transformers' own default, which may prompt or follow a folder's `auto_map`)."""
    kwargs.setdefault("trust_remote_code", False)
    try:
        return loader(name, **kwargs)
    except OSError as err:
        offline = os.environ.get("HF_HUB_OFFLINE", "0")
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(
            f"{what} {name!r} could not be loaded: it is not a local folder and the model hub could not "
            f"serve it (HF_HUB_OFFLINE={offline}; {type(err).__name__}: {first}). Pass a local path "
            "instead: a folder written by `save_pretrained` (config, weights and tokenizer/processor)."
        ) from err


def weights_fingerprint(name: str) -> str | None:
    """For a local folder, a short hash of its weight files' names and sizes (so replacing the weights
    changes the spec and the feature-cache key); None for a hub id (the id names the weights)."""
    folder = Path(name)
    if not folder.is_dir():
        return None
    entries = sorted(
        (str(p.relative_to(folder)), p.stat().st_size)
        for p in folder.rglob("*")
        if p.is_file() and p.name.endswith(_WEIGHT_SUFFIXES)
    )
    return hashlib.sha256(repr(entries).encode()).hexdigest()[:16]


def _hidden_size(config: Any) -> int:
    for name in ("hidden_size", "d_model", "embed_dim", "width"):
        value = getattr(config, name, None)
        if isinstance(value, int):
            return value
    raise ValueError(f"cannot tell the hidden size of {type(config).__name__}")


def _num_layers(config: Any) -> int | None:
    for name in ("num_hidden_layers", "n_layer", "num_layers"):
        value = getattr(config, name, None)
        if isinstance(value, int):
            return value
    return None


class HFEncoder(FrozenEncoder):
    """A frozen transformers model (dual tower or single VLM), see the module docstring."""

    kind = "hf"

    def __init__(self, cfg: EncoderConfig) -> None:
        super().__init__(cfg)
        from transformers import AutoConfig

        assert cfg.model is not None
        self.name = cfg.model
        remote = {"trust_remote_code": trust_remote_code(cfg.trust_remote_code, self.name, "encoder")}
        self.hf_config = load_pretrained(AutoConfig.from_pretrained, self.name, "encoder.model", **remote)
        model_type = getattr(self.hf_config, "model_type", "")
        self.mode = (
            cfg.hf_mode if cfg.hf_mode != "auto" else ("dual" if model_type in DUAL_TOWER_TYPES else "vlm")
        )
        if self.mode == "dual":
            self._init_dual(remote)
        else:
            self._init_vlm(remote)
        self._freeze()

    # --- dual towers ----------------------------------------------------------------------------
    def _init_dual(self, remote: dict) -> None:
        from transformers import AutoImageProcessor, AutoModel, AutoTokenizer

        cfg = self.cfg
        self.model = load_pretrained(
            AutoModel.from_pretrained, self.name, "encoder.model", dtype=cfg.torch_dtype, **remote
        )
        if not (hasattr(self.model, "vision_model") and hasattr(self.model, "text_model")):
            raise ValueError(
                f"encoder.model {self.name!r} ({type(self.model).__name__}) has no vision_model/text_model "
                "towers; set hf_mode: vlm for a single vision-language model"
            )
        self.tokenizer = load_pretrained(AutoTokenizer.from_pretrained, self.name, "tokenizer of", **remote)
        if self.tokenizer.pad_token is None:
            self.tokenizer.pad_token = self.tokenizer.eos_token or self.tokenizer.unk_token
        text_cfg, vision_cfg = self.hf_config.text_config, self.hf_config.vision_config
        check_select_layer(cfg.select_layer, _num_layers(text_cfg) or 0, f"the text tower of {self.name!r}")
        max_positions = getattr(text_cfg, "max_position_embeddings", None) or cfg.max_text_tokens
        self.text_tokens = min(cfg.max_text_tokens, max_positions)
        if self.text_tokens < cfg.max_text_tokens:
            log.warning(
                "max_text_tokens=%d exceeds the text tower's %d positions; using %d",
                cfg.max_text_tokens,
                max_positions,
                self.text_tokens,
            )
        native = getattr(vision_cfg, "image_size", None)
        try:
            processor = AutoImageProcessor.from_pretrained(self.name, **remote)
        except (OSError, ValueError) as err:
            log.warning("no image processor for %r (%s); using mean=std=0.5 at %s px", self.name, err, native)
            processor = {"size": native, "image_mean": 0.5, "image_std": 0.5}
        self.transform: ImageTransform = from_hf_image_processor(processor, cfg.image_size, native)
        self.interpolate_pos = native is not None and self.transform.size != (native, native)
        self.vision_dim, self.text_dim = _hidden_size(vision_cfg), _hidden_size(text_cfg)

    def _encode_dual(self, frames: list[Tensor], instructions: list[str]) -> EncoderOutput:
        batch, device = len(instructions), self.device
        pixels = torch.cat([self.transform(f) for f in frames]).to(self.dtype)
        kwargs = {"interpolate_pos_encoding": True} if self.interpolate_pos else {}
        vision = self.model.vision_model(pixel_values=pixels, **kwargs).last_hidden_state
        streams = [
            (v, torch.ones(v.shape[:2], dtype=torch.bool, device=device), i)
            for i, v in enumerate(vision.split(batch))
        ]
        text = self.tokenizer(
            instructions,
            padding="max_length",
            truncation=True,
            max_length=self.text_tokens,
            return_tensors="pt",
        ).to(device)
        out = self.model.text_model(
            input_ids=text["input_ids"],
            attention_mask=text["attention_mask"],
            output_hidden_states=self.cfg.select_layer is not None,
        )
        hidden = (
            out.last_hidden_state
            if self.cfg.select_layer is None
            else hidden_layer(out.hidden_states, self.cfg.select_layer, f"the text tower of {self.name!r}")
        )
        streams.append((hidden, text["attention_mask"].bool(), len(frames)))
        return concat_streams(streams, self.out_dim)

    # --- single VLMs ----------------------------------------------------------------------------
    def _init_vlm(self, remote: dict) -> None:
        from transformers import AutoModel, AutoProcessor

        cfg = self.cfg
        if cfg.image_size is not None:
            raise ValueError(
                f"EncoderConfig.image_size={cfg.image_size} cannot be used with the VLM {self.name!r}: its "
                "processor fixes the image size and the number of image tokens; leave image_size null"
            )
        self.processor = load_pretrained(AutoProcessor.from_pretrained, self.name, "processor of", **remote)
        self.model = load_pretrained(
            AutoModel.from_pretrained, self.name, "encoder.model", dtype=cfg.torch_dtype, **remote
        )
        text_cfg = (
            self.hf_config.get_text_config() if hasattr(self.hf_config, "get_text_config") else self.hf_config
        )
        self.text_dim = _hidden_size(text_cfg)
        layers = _num_layers(text_cfg)
        if layers is not None:
            check_select_layer(cfg.select_layer, layers, f"the language model of {self.name!r}")
        self.forward_args = set(inspect.signature(self.model.forward).parameters)
        tokenizer = getattr(self.processor, "tokenizer", None)
        if tokenizer is not None and tokenizer.pad_token is None:
            tokenizer.pad_token = tokenizer.eos_token or tokenizer.unk_token

    def _prompt(self, instruction: str, num_images: int) -> str:
        if getattr(self.processor, "chat_template", None):
            content = [{"type": "image"} for _ in range(num_images)] + [{"type": "text", "text": instruction}]
            return self.processor.apply_chat_template(
                [{"role": "user", "content": content}], add_generation_prompt=True, tokenize=False
            )
        image_token = getattr(self.processor, "image_token", None)
        return f"{image_token * num_images}{instruction}" if image_token else instruction

    def _encode_vlm(self, frames: list[Tensor], instructions: list[str]) -> EncoderOutput:
        images = [[f[b].cpu().numpy() for f in frames] for b in range(len(instructions))]
        prompts = [self._prompt(s, len(frames)) for s in instructions]
        inputs = self.processor(text=prompts, images=images, padding="longest", return_tensors="pt")
        inputs = {k: v.to(self.device) for k, v in inputs.items() if k in self.forward_args and k != "labels"}
        for key in ("pixel_values", "pixel_attention_mask"):
            if key in inputs and inputs[key].is_floating_point():
                inputs[key] = inputs[key].to(self.dtype)
        extra = {"use_cache": False} if "use_cache" in self.forward_args else {}
        out = self.model(**inputs, output_hidden_states=True, return_dict=True, **extra)
        hidden_states = getattr(out, "hidden_states", None)
        if hidden_states is None and hasattr(out, "language_model_outputs"):
            hidden_states = out.language_model_outputs.hidden_states
        if hidden_states is None:
            raise ValueError(
                f"{type(self.model).__name__} returned no hidden_states; it cannot serve as a VLM encoder"
            )
        layer = -1 if self.cfg.select_layer is None else self.cfg.select_layer
        tokens = hidden_layer(hidden_states, layer, f"the language model of {self.name!r}")
        mask = inputs.get("attention_mask")
        mask = (
            torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
            if mask is None
            else mask.bool()
        )
        ids = torch.full((tokens.shape[1],), len(frames), dtype=torch.long, device=tokens.device)
        return EncoderOutput(tokens, mask, ids)

    # --- common ---------------------------------------------------------------------------------
    def _encode(self, frames: list[Tensor], instructions: list[str]) -> EncoderOutput:
        return (
            self._encode_dual(frames, instructions)
            if self.mode == "dual"
            else self._encode_vlm(frames, instructions)
        )

    @property
    def out_dim(self) -> int:
        return max(self.vision_dim, self.text_dim) if self.mode == "dual" else self.text_dim

    @property
    def image_size(self) -> tuple[int, int] | None:
        if self.mode == "dual":
            return self.transform.size
        return hf_size(getattr(getattr(self.processor, "image_processor", None), "size", None))

    def _spec_extra(self) -> dict[str, Any]:
        extra: dict[str, Any] = {
            "hf_mode": self.mode,
            "model_type": getattr(self.hf_config, "model_type", None),
            "weights": weights_fingerprint(self.name),
        }
        if self.mode == "dual":
            extra.update(preprocess=self.transform.spec(), text_tokens=self.text_tokens)
            extra.update(vision_dim=self.vision_dim, text_dim=self.text_dim)
        return extra
