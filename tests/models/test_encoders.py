"""Frozen VL encoders: shapes, masks, frozen-ness, forced eval, select_layer, loading and errors.

Every hf model is built from a small config, saved with save_pretrained and loaded back through the
encoder by local path (the real from_pretrained path); the timm test uses the real all-MiniLM-L6-v2.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from tests.conftest import CONFIG_DIR, F32_TOL
from vla.models.encoders import EncoderConfig, EncoderOutput, build_encoder
from vla.models.encoders.preprocess import ImageTransform

CAMS = ["image.agentview", "image.wrist"]  # canonical features; raw below
RAW_CAMS = ["agentview_image", "robot0_eye_in_hand_image"]
WORDS = [
    "pick",
    "up",
    "the",
    "red",
    "cube",
    "lift",
    "open",
    "door",
    "stack",
    "block",
    "place",
    "can",
    "in",
    "bin",
    "a",
]


def images(batch: int = 2, size: tuple[int, int] = (40, 48), seed: int = 0) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return {k: torch.randint(0, 256, (batch, *size, 3), generator=gen, dtype=torch.uint8) for k in CAMS}


def tiny_tokenizer():
    """A word-level tokenizer built offline from a few words (no hub)."""
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    vocab = {"<pad>": 0, "<unk>": 1, "<bos>": 2, "<eos>": 3, **{w: i + 4 for i, w in enumerate(WORDS)}}
    tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    return PreTrainedTokenizerFast(
        tokenizer_object=tok, unk_token="<unk>", pad_token="<pad>", bos_token="<bos>", eos_token="<eos>"
    )


TOWER = {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 2, "num_attention_heads": 2}


@pytest.fixture(scope="module")
def siglip_dir(tmp_path_factory) -> Path:
    from transformers import SiglipConfig, SiglipImageProcessor, SiglipModel

    folder = tmp_path_factory.mktemp("siglip")
    torch.manual_seed(0)
    text = {**TOWER, "vocab_size": 64, "max_position_embeddings": 16, "attention_dropout": 0.5}
    text.update(bos_token_id=2, eos_token_id=3, pad_token_id=0)
    config = SiglipConfig(
        text_config=text, vision_config={**TOWER, "image_size": 32, "patch_size": 8, "attention_dropout": 0.5}
    )
    SiglipModel(config).save_pretrained(folder)
    tiny_tokenizer().save_pretrained(folder)
    SiglipImageProcessor(
        size={"height": 32, "width": 32}, image_mean=[0.5] * 3, image_std=[0.5] * 3
    ).save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def paligemma_dir(tmp_path_factory) -> Path:
    from transformers import (
        PaliGemmaConfig,
        PaliGemmaForConditionalGeneration,
        PaliGemmaProcessor,
        SiglipImageProcessor,
    )

    folder = tmp_path_factory.mktemp("paligemma")
    image_processor = SiglipImageProcessor(size={"height": 32, "width": 32})
    image_processor.image_seq_length = 16  # (32 / 8) ** 2 patches
    processor = PaliGemmaProcessor(image_processor=image_processor, tokenizer=tiny_tokenizer())
    torch.manual_seed(0)
    config = PaliGemmaConfig(
        vision_config={**TOWER, "image_size": 32, "patch_size": 8, "projection_dim": 32},
        text_config={
            **TOWER,
            "num_hidden_layers": 4,
            "vocab_size": len(processor.tokenizer),
            "num_key_value_heads": 1,
            "head_dim": 16,
        },
        image_token_index=processor.image_token_id,
        projection_dim=32,
    )
    PaliGemmaForConditionalGeneration(config).save_pretrained(folder)
    processor.save_pretrained(folder)
    return folder


def check_output(out: EncoderOutput, batch: int, tokens: int, width: int) -> None:
    assert out.tokens.shape == (batch, tokens, width)
    assert out.mask.shape == (batch, tokens) and out.mask.dtype == torch.bool
    assert out.source_ids.shape == (tokens,) and out.source_ids.dtype == torch.long
    assert torch.isfinite(out.tokens).all()
    assert not out.tokens.requires_grad


def check_frozen(encoder, imgs, instructions) -> None:
    """No trainable params; a backward through a downstream layer leaves the encoder untouched."""
    before = {k: v.clone() for k, v in encoder.state_dict().items()}
    assert all(not p.requires_grad for p in encoder.parameters())
    out = encoder(imgs, instructions)
    head = torch.nn.Linear(out.tokens.shape[-1], 1)
    loss = (head(out.tokens.float()).squeeze(-1) * out.mask).sum()
    loss.backward()
    assert head.weight.grad is not None
    assert all(p.grad is None for p in encoder.parameters())
    after = encoder.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


def check_forced_eval(encoder, inner: torch.nn.Module, imgs, instructions) -> None:
    encoder.train()
    assert not encoder.training and not inner.training
    assert not any(m.training for m in encoder.modules())
    inner.train()  # even a direct call on the inner model is undone by the next forward
    first = encoder(imgs, instructions).tokens
    assert not inner.training
    assert torch.equal(first, encoder(imgs, instructions).tokens)  # dropout inactive


# --- config -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("kind", "resnet"),
        ("dtype", "float64"),
        ("camera_keys", []),
        ("select_layer", "12"),
        ("image_size", 4),
        ("max_text_tokens", 0),
        ("hf_mode", "both"),
    ],
)
def test_config_bad_values_name_the_field(field: str, value) -> None:
    with pytest.raises(ValueError, match=field):
        EncoderConfig(**{field: value})


def test_config_requires_model_for_hf_and_timm() -> None:
    for kind in ("hf", "timm"):
        with pytest.raises(ValueError, match="model"):
            EncoderConfig(kind=kind)


def test_yaml_configs_instantiate() -> None:
    from hydra.utils import instantiate

    files = sorted((Path(CONFIG_DIR) / "model" / "encoder").glob("*.yaml"))
    assert {f.stem for f in files} >= {"tiny", "timm_minilm", "siglip", "paligemma", "eagle_like"}
    for file in files:
        cfg = instantiate(OmegaConf.load(file), _convert_="all")
        assert isinstance(cfg, EncoderConfig), file.name
        assert cfg.camera_keys == ([] if cfg.kind == "text" else CAMS), file.name
    encoder = build_encoder(instantiate(OmegaConf.load(Path(CONFIG_DIR) / "model/encoder/tiny.yaml")))
    check_output(encoder(images(1), ["lift"]), 1, 2 * 16 + 32, 32)


# --- tiny -------------------------------------------------------------------------------------------


def test_tiny_shapes_mask_spec_and_warning(caplog) -> None:
    with caplog.at_level(logging.WARNING):
        encoder = build_encoder({"kind": "tiny", "camera_keys": CAMS, "max_text_tokens": 8})
    assert "NOT pretrained" in caplog.text and "not pretrained" in (type(encoder).__doc__ or "").lower()
    out = encoder(images(), ["lift the cube", "up"])
    check_output(out, 2, 2 * 16 + 8, 32)
    assert out.source_ids.tolist() == [0] * 16 + [1] * 16 + [2] * 8
    assert out.mask[:, :32].all()
    assert out.mask[0, 32:].all() and out.mask[1, 32:].tolist() == [True, True] + [False] * 6
    spec = encoder.spec()
    assert json.loads(json.dumps(spec)) == spec
    assert spec["kind"] == "tiny" and spec["camera_keys"] == RAW_CAMS and spec["image_size"] == [32, 32]
    assert encoder.out_dim == 32 and encoder.camera_keys == CAMS


def test_tiny_is_deterministic_per_seed() -> None:
    imgs = images()
    a, b = build_encoder({"seed": 3}), build_encoder({"seed": 3})
    assert torch.equal(a(imgs, ["x", "y"]).tokens, b(imgs, ["x", "y"]).tokens)
    assert not torch.equal(a(imgs, ["x", "y"]).tokens, build_encoder({"seed": 4})(imgs, ["x", "y"]).tokens)


def test_tiny_frozen_and_forced_eval() -> None:
    encoder = build_encoder({"kind": "tiny", "dropout": 0.5})
    check_frozen(encoder, images(), ["lift", "stack"])
    check_forced_eval(encoder, encoder.layers[0], images(), ["lift", "stack"])


def test_tiny_select_layer_and_dtype() -> None:
    imgs, text = images(), ["lift", "stack"]
    outs = [build_encoder({"select_layer": k})(imgs, text).tokens for k in (None, 0, 1, 2)]
    for i in range(len(outs)):
        for j in range(i + 1, len(outs)):
            assert not torch.allclose(outs[i], outs[j])
    with pytest.raises(ValueError, match="select_layer"):
        build_encoder({"select_layer": 3})
    assert build_encoder({"dtype": "bfloat16"})(imgs, text).tokens.dtype == torch.bfloat16


def test_missing_camera_and_bad_shapes_name_the_key() -> None:
    encoder = build_encoder({})
    imgs = images()
    with pytest.raises(ValueError, match=r"image\.wrist") as err:
        encoder({"image.agentview": imgs["image.agentview"]}, ["a", "b"])
    assert "(2, 40, 48, 3)" in str(err.value)
    with pytest.raises(ValueError, match=r"image.agentview.*\(2, 3, 40, 48\)"):
        encoder({**imgs, "image.agentview": imgs["image.agentview"].permute(0, 3, 1, 2)}, ["a", "b"])
    with pytest.raises(ValueError, match=r"image.agentview.*float32"):
        encoder({**imgs, "image.agentview": imgs["image.agentview"].float()}, ["a", "b"])
    with pytest.raises(ValueError, match="3 instructions"):
        encoder(imgs, ["a", "b", "c"])


def test_preprocess_keeps_row_zero_on_top() -> None:
    img = torch.zeros(1, 20, 30, 3, dtype=torch.uint8)
    img[:, :10] = 255  # top half white
    x = ImageTransform((16, 16), (0.5,) * 3, (0.5,) * 3)(img)
    assert x.shape == (1, 3, 16, 16)
    assert torch.allclose(x[:, :, :7], torch.ones(1)) and torch.allclose(x[:, :, 9:], -torch.ones(1))


# --- hf: SigLIP-like dual tower -----------------------------------------------------------------------


def test_siglip_dual_tower_from_local_path(siglip_dir: Path) -> None:
    encoder = build_encoder({"kind": "hf", "model": str(siglip_dir), "max_text_tokens": 8})
    assert encoder.mode == "dual" and encoder.out_dim == 32
    assert encoder.transform.size == (32, 32) and encoder.transform.mean == (0.5, 0.5, 0.5)
    imgs = images()
    out = encoder(imgs, ["pick up the red cube", "lift"])
    check_output(out, 2, 2 * 16 + 8, 32)
    assert out.source_ids.tolist() == [0] * 16 + [1] * 16 + [2] * 8
    assert out.mask[0].sum() == 32 + 5 and out.mask[1].sum() == 32 + 1
    assert not torch.equal(out.tokens[:, :16], out.tokens[:, 16:32])  # two cameras, two streams
    spec = encoder.spec()
    assert spec["hf_mode"] == "dual" and spec["weights"] and spec["preprocess"]["size"] == [32, 32]
    check_frozen(encoder, imgs, ["lift", "stack"])
    check_forced_eval(encoder, encoder.model, imgs, ["lift", "stack"])
    layer1 = build_encoder({"kind": "hf", "model": str(siglip_dir), "max_text_tokens": 8, "select_layer": 1})
    other = layer1(imgs, ["pick up the red cube", "lift"]).tokens
    assert torch.equal(other[:, :32], out.tokens[:, :32]) and not torch.allclose(
        other[:, 32:], out.tokens[:, 32:]
    )
    # another image size: positional embeddings are interpolated, the patch count follows
    bigger = build_encoder({"kind": "hf", "model": str(siglip_dir), "max_text_tokens": 8, "image_size": 48})
    check_output(bigger(imgs, ["a", "b"]), 2, 2 * 36 + 8, 32)
    assert bigger.spec() != spec


# --- hf: PaliGemma-like single VLM --------------------------------------------------------------------


def test_paligemma_vlm_from_local_path(paligemma_dir: Path) -> None:
    base = {"kind": "hf", "model": str(paligemma_dir), "select_layer": 2}
    encoder = build_encoder(base)
    assert encoder.mode == "vlm" and encoder.out_dim == 32
    imgs = images()
    out = encoder(imgs, ["pick up the red cube", "lift"])
    # 2 cameras x 16 image tokens + <bos> + the longest instruction (5 words)
    check_output(out, 2, 2 * 16 + 1 + 5, 32)
    assert out.mask[0].all() and out.mask[1].sum() == 2 * 16 + 1 + 1
    assert (out.source_ids == 2).all()
    assert encoder.spec()["select_layer"] == 2 and encoder.spec()["image_size"] == [32, 32]
    check_frozen(encoder, imgs, ["lift", "stack"])
    check_forced_eval(encoder, encoder.model, imgs, ["lift", "stack"])
    last = build_encoder({**base, "select_layer": None})(imgs, ["pick up the red cube", "lift"]).tokens
    first = build_encoder({**base, "select_layer": 1})(imgs, ["pick up the red cube", "lift"]).tokens
    assert not torch.allclose(first, out.tokens) and not torch.allclose(last, out.tokens)
    with pytest.raises(ValueError, match="select_layer"):
        build_encoder({**base, "select_layer": 5})
    with pytest.raises(ValueError, match="image_size"):
        build_encoder({**base, "image_size": 64})


CHAT_TEMPLATE = (
    "{% for m in messages %}{{ m['role'] }}:{% for c in m['content'] %}{% if c['type'] == 'image' %}<image>"
    "{% else %} {{ c['text'] }}{% endif %}{% endfor %}<end_of_utterance>\n{% endfor %}"
    "{% if add_generation_prompt %}Assistant:{% endif %}"
)


def test_idefics3_like_vlm_uses_the_chat_template(tmp_path: Path) -> None:
    """SmolVLM/Idefics3-like: the prompt comes from the processor's chat template."""
    from transformers import (
        Idefics3Config,
        Idefics3ForConditionalGeneration,
        Idefics3ImageProcessor,
        Idefics3Processor,
    )

    tok = tiny_tokenizer()
    specials = ["<fake_token_around_image>", "<image>", "<end_of_utterance>", "<global-img>"]
    tok.add_special_tokens({"additional_special_tokens": specials})
    image_processor = Idefics3ImageProcessor(
        do_image_splitting=False, size={"longest_edge": 32}, max_image_size={"longest_edge": 32}
    )
    processor = Idefics3Processor(image_processor, tok, image_seq_len=4, chat_template=CHAT_TEMPLATE)
    torch.manual_seed(0)
    config = Idefics3Config(
        vision_config={**TOWER, "image_size": 32, "patch_size": 8},
        text_config={**TOWER, "model_type": "llama", "vocab_size": len(tok), "num_key_value_heads": 1},
        image_token_id=tok.convert_tokens_to_ids("<image>"),
        scale_factor=2,
    )
    Idefics3ForConditionalGeneration(config).save_pretrained(tmp_path)
    processor.save_pretrained(tmp_path)
    encoder = build_encoder({"kind": "hf", "model": str(tmp_path), "select_layer": 1})
    assert (
        encoder.mode == "vlm"
        and encoder._prompt("lift", 2) == "user:<image><image> lift<end_of_utterance>\nAssistant:"
    )
    out = encoder(images(), ["pick up the red cube", "lift"])
    assert out.tokens.shape[0] == 2 and out.tokens.shape[2] == 32
    assert out.mask.sum(1)[0] - out.mask.sum(1)[1] == 4  # the instructions differ by 4 words
    check_frozen(encoder, images(), ["lift", "stack"])


def test_unreachable_hub_id_fails_with_local_path_hint() -> None:
    """Offline (HF_HUB_OFFLINE=1, as make test sets), the hub is never retried: a clear error names the id.
    How fast that is belongs to a benchmark, not to an assertion on a loaded machine."""
    with pytest.raises(ValueError, match=r"no-such-org/no-such-model.*local path"):
        build_encoder({"kind": "hf", "model": "no-such-org/no-such-model"})
    with pytest.raises(ValueError, match=r"no-such-org/no-such-text.*local path"):
        build_encoder(
            {
                "kind": "timm",
                "model": "resnet18",
                "pretrained": False,
                "text_model": "no-such-org/no-such-text",
            }
        )


# --- timm tower + real MiniLM ---------------------------------------------------------------------------


def test_timm_vit_with_real_minilm() -> None:
    cfg = {
        "kind": "timm",
        "model": "vit_tiny_patch16_224",
        "pretrained": False,
        "image_size": 32,
        "max_text_tokens": 8,
    }
    encoder = build_encoder(cfg)
    assert encoder.text.bundled and encoder.out_dim == 384 and encoder.vision_dim == 192
    assert encoder.transform.mean == (0.5, 0.5, 0.5)  # from timm's resolve_data_config
    imgs = images()
    out = encoder(imgs, ["pick up the red cube", "lift"])
    vision_tokens = 1 + (32 // 16) ** 2  # cls + patches, per camera
    check_output(out, 2, 2 * vision_tokens + 8, 384)
    assert (out.tokens[:, : 2 * vision_tokens, 192:] == 0).all()  # narrower vision stream zero-padded
    assert (out.tokens[:, 2 * vision_tokens :][out.mask[:, 2 * vision_tokens :]].abs().sum(-1) > 0).all()
    # "[CLS] pick up the red cube [SEP]" = 7 tokens; "[CLS] lift [SEP]" = 3
    assert out.mask[:, 2 * vision_tokens :].sum(1).tolist() == [7, 3]
    spec = encoder.spec()
    assert "all-MiniLM-L6-v2" in spec["text_model"] and spec["pretrained"] is False
    check_frozen(encoder, imgs, ["lift", "stack"])
    check_forced_eval(encoder, encoder.text.model, imgs, ["lift", "stack"])  # MiniLM has dropout 0.1
    # the real MiniLM: related instructions are closer than unrelated ones (mean-pooled tokens)
    hidden, mask = encoder.text(["lift the cube", "pick up the cube", "open the door"], torch.device("cpu"))
    pooled = torch.nn.functional.normalize(
        (hidden * mask[..., None]).sum(1) / mask.sum(1, keepdim=True), dim=-1
    )
    assert pooled[0] @ pooled[1] > pooled[0] @ pooled[2]
    other = build_encoder({**cfg, "select_layer": 3})(imgs, ["pick up the red cube", "lift"]).tokens
    assert torch.equal(other[:, : 2 * vision_tokens], out.tokens[:, : 2 * vision_tokens])
    assert not torch.allclose(other, out.tokens)


def test_timm_cnn_flattens_feature_map_and_pads_text() -> None:
    encoder = build_encoder(
        {"kind": "timm", "model": "resnet18", "pretrained": False, "image_size": 64, "max_text_tokens": 4}
    )
    out = encoder(images(1), ["lift"])
    check_output(out, 1, 2 * 4 + 4, 512)  # 64 px / stride 32 = 2x2 tokens per camera
    assert (out.tokens[:, 8:, 384:] == 0).all()  # text (384) zero-padded to the CNN's 512
    with pytest.raises(ValueError, match="checkpoint_path"):
        build_encoder({"kind": "timm", "model": "resnet18", "checkpoint_path": "/no/such/weights.pth"})
    with pytest.raises(ValueError, match="not a timm model"):
        build_encoder({"kind": "timm", "model": "no_such_net"})


@pytest.mark.parametrize("fixture", ["siglip_dir", "paligemma_dir"])
def test_hf_encoders_train_the_head(fixture: str, request, tmp_path: Path) -> None:
    """A dual tower and a single VLM, loaded by local path, through training steps of the GR00T head:
    the head's loss falls and the frozen encoder neither changes nor gets gradients."""
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    model_dir = request.getfixturevalue(fixture)
    head = {
        "kind": "groot",
        "hidden_dim": 32,
        "num_layers": 2,
        "num_heads": 4,
        "output_dim": 32,
        "encoder_hidden_dim": 32,
        "vl_adapter_heads": 4,
        "num_future_tokens": 2,
    }
    encoder = {"kind": "hf", "model": str(model_dir), "camera_keys": ["image.agentview"]}
    torch.manual_seed(0)
    policy = FlowPolicy(
        PolicyConfig(state_keys=["s"], horizon=4, head=head, encoder=encoder), DataSpec({"s": 3}, 7)
    )
    policy.fit_normalizers(torch.randn(20, 3), torch.rand(20, 7) * 2 - 1)
    before = {n: p.detach().clone() for n, p in policy.encoder.named_parameters()}
    batch = {
        "obs": {"s": torch.randn(4, 3), **images(4, seed=1), "instruction": ["lift the cube"] * 4},
        "actions": torch.rand(4, 4, 7) * 2 - 1,
    }
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=3e-3)
    losses = []
    for step in range(15):
        loss = policy.compute_loss(batch, generator=torch.Generator().manual_seed(step % 3))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert sum(losses[-3:]) < sum(losses[:3])
    for name, param in policy.encoder.named_parameters():
        assert param.grad is None and torch.equal(param, before[name]), name


def test_instruction_features_are_cached_exactly() -> None:
    """Rollouts re-encode the same instruction at every replan: the text encoder keeps each one's features,
    equal to encoding the batch afresh, and keeps inference-mode tensors apart from training ones."""
    encoder = build_encoder({"kind": "text", "max_text_tokens": 8})
    texts = ["lift the red cube", "open the door", "lift the red cube"]
    first = encoder({}, texts).tokens
    text = encoder.text
    fresh, _ = text._encode(texts, torch.device("cpu"))
    assert torch.allclose(first, fresh, atol=1e-5) and len(text._cache) == 2
    assert torch.equal(encoder({}, texts[::-1]).tokens, first.flip(0))  # served from the cache
    with torch.inference_mode():
        inside = encoder({}, texts[:1]).tokens
    torch.testing.assert_close(inside, first[:1], **F32_TOL)  # a batch of 1 vs a batch of 3
    assert len(text._cache) == 3
    assert not encoder({}, texts[:1]).tokens.is_inference()


def test_the_instruction_cache_is_bounded_in_bytes_and_keeps_the_recent_ones() -> None:
    """A served policy's clients choose the prompts: the cache holds at most CACHE_BYTES of texts and
    features (evicting the least recently used), not one entry per distinct prompt ever seen."""
    encoder = build_encoder({"kind": "text", "max_text_tokens": 8})
    text = encoder.text
    encoder({}, ["warm up"])
    entry = text.cache_bytes  # one short prompt's features
    text.CACHE_BYTES = 3 * entry + 3 * 1000  # room for about three entries of 1000-character prompts
    prompts = [f"{i:04d}" + "x" * 996 for i in range(12)]
    for i, prompt in enumerate(prompts):
        encoder({}, [prompt])
        if i >= 1:
            encoder({}, [prompts[0]])  # kept recent: never evicted
        assert text.cache_bytes <= text.CACHE_BYTES
    kept = [key[0] for key in text._cache]
    assert prompts[0] in kept and prompts[1] not in kept and len(kept) <= 3
    assert text.cache_bytes == sum(
        len(k[0]) + v[0].numel() * 4 + v[1].numel() for k, v in text._cache.items()
    )
