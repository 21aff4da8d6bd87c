"""Feature cache: a second call is a hit with identical features; encoder or data changes rebuild;
entries are published atomically (no temp files left, nothing half-written after a failure)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import F32_TOL
from vla.data.feature_cache import FeatureCache
from vla.data.hdf5 import Episode, write_dataset
from vla.models.encoders import build_encoder

CAMS = ["agentview_image", "robot0_eye_in_hand_image"]
LENGTHS = (5, 3)


def episodes(seed: int = 0, lengths=LENGTHS) -> list[Episode]:
    rng = np.random.default_rng(seed)
    out = []
    for n in lengths:
        obs = {k: rng.integers(0, 256, (n, 16, 16, 3), dtype=np.uint8) for k in CAMS}
        obs["robot0_eef_pos"] = rng.normal(size=(n, 3))
        out.append(
            Episode(
                obs=obs,
                actions=rng.normal(size=(n, 7)),
                rewards=np.zeros(n),
                dones=np.zeros(n),
                states=np.zeros((n, 2)),
            )
        )
    return out


def write(path: Path, seed: int = 0) -> Path:
    write_dataset(path, episodes(seed), env_args={"env_name": "Lift"}, overwrite=True)
    return path


def encoder(**overrides):
    return build_encoder(
        {"kind": "tiny", "max_text_tokens": 8, "image_size": 16, "patch_size": 8, **overrides}
    )


def leftovers(cache_dir: Path) -> list[str]:
    return [p.name for p in cache_dir.rglob("*") if ".tmp" in p.name]


def test_build_then_hit_identical_and_matches_the_encoder(tmp_path: Path) -> None:
    data, cache = write(tmp_path / "demos.hdf5"), FeatureCache(tmp_path / "cache", progress=False)
    enc = encoder()
    first = cache.get_or_build(enc, data, "lift the cube", batch_size=2)
    assert cache.last_hit is False and first.hit is False and len(first) == 2
    tokens_per_frame = 2 * 4 + 8
    assert [ep.tokens.shape for ep in first] == [(n, tokens_per_frame, 32) for n in LENGTHS]
    assert [ep.mask.shape for ep in first] == [(n, tokens_per_frame) for n in LENGTHS]
    assert first[0].tokens.dtype == np.float32 and first[0].mask.dtype == np.bool_
    assert first.source_ids.tolist() == [0] * 4 + [1] * 4 + [2] * 8
    # the cached features are exactly what the encoder gives on the frames: the file's raw keys
    # (agentview_image) read for the features it names (image.agentview)
    ep, names = episodes()[1], ["image.agentview", "image.wrist"]
    assert enc.camera_keys == names
    frames = {name: torch.from_numpy(ep.obs[k]) for name, k in zip(names, CAMS, strict=True)}
    direct = enc(frames, ["lift the cube"] * len(ep))
    np.testing.assert_allclose(first[1].tokens, direct.tokens.numpy(), **F32_TOL)  # other batch size
    np.testing.assert_array_equal(first[1].mask, direct.mask.numpy())

    second = FeatureCache(tmp_path / "cache", progress=False).get_or_build(
        encoder(), data, "lift the cube", batch_size=3
    )
    assert second.hit is True and second.key == first.key and second.path == first.path
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.tokens, b.tokens)
        np.testing.assert_array_equal(a.mask, b.mask)
    assert leftovers(tmp_path / "cache") == []
    assert len(list((tmp_path / "cache").iterdir())) == 1


def test_encoder_config_or_instruction_change_rebuilds(tmp_path: Path) -> None:
    data, cache = write(tmp_path / "demos.hdf5"), FeatureCache(tmp_path / "cache", progress=False)
    base = cache.get_or_build(encoder(), data, "lift")
    keys = {base.key}
    for enc, text in [
        (encoder(select_layer=1), "lift"),
        (encoder(image_size=32), "lift"),
        (encoder(dtype="float16"), "lift"),
        (encoder(), "stack the blocks"),
    ]:
        built = cache.get_or_build(enc, data, text)
        assert built.hit is False and built.key not in keys
        keys.add(built.key)
        assert cache.get_or_build(enc, data, text).hit is True
    assert cache.get_or_build(encoder(dtype="float16"), data, "lift")[0].tokens.dtype == np.float16
    assert cache.get_or_build(encoder(), data, "lift").hit is True  # the others did not evict it
    assert cache.get_or_build(encoder(image_size=32), data, "lift")[0].tokens.shape[1] == 2 * 16 + 8


def test_dataset_change_rebuilds_and_drops_the_stale_entry(tmp_path: Path) -> None:
    data, cache = write(tmp_path / "demos.hdf5"), FeatureCache(tmp_path / "cache", progress=False)
    old = cache.get_or_build(encoder(), data, "lift")
    write(data, seed=1)  # rewritten in place: other frames
    new = cache.get_or_build(encoder(), data, "lift")
    assert new.hit is False and new.key != old.key
    assert not np.array_equal(np.asarray(new[0].tokens), np.asarray(old[0].tokens))
    assert not old.path.exists() and new.path.exists()
    assert cache.get_or_build(encoder(), data, "lift").hit is True


def test_in_memory_episodes(tmp_path: Path) -> None:
    cache = FeatureCache(tmp_path / "cache", progress=False)
    eps = episodes()
    built = cache.get_or_build(encoder(), instructions=["lift", "stack"], episodes=eps)
    assert built.hit is False and [len(e) for e in built] == list(LENGTHS)
    assert cache.get_or_build(encoder(), instructions=["lift", "stack"], episodes=eps).hit is True
    eps[1].obs[CAMS[0]][2, 0, 0, 0] ^= 1  # one pixel of one frame
    assert cache.get_or_build(encoder(), instructions=["lift", "stack"], episodes=eps).hit is False
    with pytest.raises(ValueError, match="2 episodes"):
        cache.get_or_build(encoder(), instructions=["lift"] * 3, episodes=eps)


def test_failed_build_leaves_nothing_and_bad_inputs_are_named(tmp_path: Path) -> None:
    data, cache_dir = write(tmp_path / "demos.hdf5"), tmp_path / "cache"
    cache = FeatureCache(cache_dir, progress=False)
    enc, calls = encoder(), []
    original = enc.forward

    def failing(images, instructions):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("encoder crashed mid-build")
        return original(images, instructions)

    enc.forward = failing
    with pytest.raises(RuntimeError, match="mid-build"):
        cache.get_or_build(enc, data, "lift", batch_size=2)
    assert list(cache_dir.iterdir()) == []  # no temp dir, no half-written entry
    with pytest.raises(ValueError, match="wrist_image"):
        cache.get_or_build(encoder(camera_keys=["image.agentview", "wrist_image"]), data, "lift")
    with pytest.raises(FileNotFoundError):
        cache.get_or_build(encoder(), tmp_path / "missing.hdf5", "lift")
