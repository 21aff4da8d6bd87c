"""Cameras are features (issue #40): `image.agentview` and `image.wrist` name the simulator's
`agentview_image` and `robot0_eye_in_hand_image`. What is hashed keeps the raw keys: feature-cache keys,
encoder specs and checkpoint fingerprints pinned here were computed before cameras were features."""

from __future__ import annotations

import numpy as np
import torch

from vla.data.feature_cache import FeatureCache
from vla.data.hdf5 import Episode
from vla.models.encoders import build_encoder
from vla.utils.fingerprint import digest_json

RAW_CAMS = ["agentview_image", "robot0_eye_in_hand_image"]
TINY = {"kind": "tiny", "max_text_tokens": 8, "image_size": 16, "patch_size": 8}
HEAD = {"kind": "mlp", "hidden_dim": 32}
# at 2a1ef7b, before cameras were features
SPEC_DIGEST = "3ab827a99a8e8a1c760ed560ce7efd95888bb5ed4ab665418e4d7942abd92eb3"
CACHE_KEY = "5d41011152b928ecb2766a821cc10cce63f27b46120fe04e9338d56ad524deb8"
CKPT_DIGEST = "d462b71b8eb47c945fbf85b15d0eafd3a0adb531a67c1aa427748249b96307f0"


def camera_episodes() -> list[Episode]:
    """Two short episodes as a file or a collection holds them: the simulator's raw keys."""
    rng = np.random.default_rng(0)
    out = []
    for n in (4, 2):
        obs = {k: rng.integers(0, 256, (n, 16, 16, 3), dtype=np.uint8) for k in RAW_CAMS}
        obs["robot0_eef_pos"] = rng.normal(size=(n, 3))
        out.append(Episode(obs, rng.normal(size=(n, 7)), np.zeros(n), np.zeros(n), np.zeros((n, 2))))
    return out


def test_the_feature_cache_key_and_the_encoder_spec_keep_their_digests(tmp_path) -> None:
    """Computed at 2a1ef7b, when encoders named raw camera keys: the shared cache keeps its entries."""
    encoder = build_encoder(TINY)
    assert digest_json(encoder.spec()) == SPEC_DIGEST
    cache = FeatureCache(tmp_path / "cache", progress=False)
    identity = cache._identity(encoder, None, camera_episodes(), ["lift", "lift"])
    assert cache._key(identity) == CACHE_KEY


def test_a_vision_checkpoint_keeps_its_fingerprint() -> None:
    """Computed at 2a1ef7b: the evaluation key of a vision policy's checkpoint holds."""
    from vla.persist.checkpoint import checkpoint_fingerprint
    from vla.persist.payload import policy_payload
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    cfg = PolicyConfig(state_keys=["eef_pos"], horizon=4, head=HEAD, encoder=TINY)
    policy = FlowPolicy(cfg, DataSpec({"eef_pos": 3}, 7))
    ckpt = {"state_dict": {f"policy.{k}": v for k, v in policy.state_dict().items()}}
    ckpt["vla"] = policy_payload(policy)
    assert checkpoint_fingerprint(ckpt) == CKPT_DIGEST


def test_cameras_are_image_features_of_both_kinds() -> None:
    import pytest

    from vla.envs.features import camera_of, features, observe, recorded_config
    from vla.models.encoders import EncoderConfig

    for kind in ("robosuite", "libero"):
        cams = {k: f for k, f in features(kind).items() if f.type == "image"}
        assert {k: f.raw for k, f in cams.items()} == dict(zip(["image.agentview", "image.wrist"], RAW_CAMS))
    from vla.envs.libero_tasks import CAMERAS

    assert [camera_of(k) for k in ("image.agentview", "image.wrist")] == list(CAMERAS)
    assert observe({"agentview_image": 1, "robot0_eye_in_hand_image": 2}, "libero") == {
        "image.agentview": 1,
        "image.wrist": 2,
    }
    assert EncoderConfig().camera_keys == ["image.agentview", "image.wrist"]
    with pytest.raises(ValueError, match=r"'agentview_image'.*\['image.agentview'\]"):
        EncoderConfig(camera_keys=["agentview_image"])
    node = {"model": {"policy": {"encoder": {"camera_keys": ["image.wrist"]}}}}
    assert recorded_config(node)["model"]["policy"]["encoder"]["camera_keys"] == [RAW_CAMS[1]]


def test_a_vision_policy_saved_with_raw_cameras_loads_under_features(tmp_path) -> None:
    """A pretrained dir and a .ckpt as 2a1ef7b wrote them (the encoder names `agentview_image`): they load
    with canonical cameras, sample what they sampled and keep their fingerprints."""
    import json

    from vla.persist.checkpoint import policy_fingerprint
    from vla.persist.load import load_any
    from vla.persist.payload import policy_payload
    from vla.persist.pretrained import save_pretrained
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    cfg = PolicyConfig(state_keys=["eef_pos"], horizon=4, head=HEAD, encoder=TINY)
    policy = FlowPolicy(cfg, DataSpec({"eef_pos": 3}, 7))
    policy.fit_normalizers(torch.randn(50, 3), torch.rand(50, 7) * 2 - 1)
    folder = save_pretrained(policy.eval(), tmp_path / "old")
    config = json.loads((folder / "config.json").read_text())
    assert config["encoder_spec"]["camera_keys"] == RAW_CAMS  # the spec kept its raw names
    config["policy"]["encoder"]["camera_keys"] = RAW_CAMS  # as the old code wrote it
    (folder / "config.json").write_text(json.dumps(config, indent=1, sort_keys=True) + "\n")
    entry = policy_payload(policy)
    entry["policy"]["encoder"]["camera_keys"] = RAW_CAMS
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"state_dict": state, "vla": entry}, tmp_path / "old.ckpt")
    new = tmp_path / "new.ckpt"
    torch.save({"state_dict": state, "vla": policy_payload(policy)}, new)
    assert policy_fingerprint(new) == policy_fingerprint(tmp_path / "old.ckpt")
    rng = np.random.default_rng(0)
    obs = {
        "eef_pos": rng.normal(size=(2, 3)).astype(np.float32),
        "image.agentview": rng.integers(0, 256, (2, 16, 16, 3), dtype=np.uint8),
        "image.wrist": rng.integers(0, 256, (2, 16, 16, 3), dtype=np.uint8),
        "instruction": ["lift", "lift"],
    }
    want = policy.sample_chunks(obs, 2, seeds=[1, 2]).raw
    for source in (folder, tmp_path / "old.ckpt"):
        before = policy_fingerprint(source)
        loaded = load_any(source)
        assert loaded.encoder.camera_keys == ["image.agentview", "image.wrist"]
        assert torch.equal(loaded.sample_chunks(obs, 2, seeds=[1, 2]).raw, want)
        assert policy_fingerprint(source) == before


def test_the_server_takes_raw_camera_keys_from_clients_as_before() -> None:
    import pytest

    from vla.deploy.session import RequestError, Session
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    enc = {**TINY, "camera_keys": ["image.agentview"]}
    cfg = PolicyConfig(state_keys=["eef_pos"], horizon=4, head=HEAD, encoder=enc)
    policy = FlowPolicy(cfg, DataSpec({"eef_pos": 3}, 7))
    policy.fit_normalizers(torch.randn(50, 3), torch.rand(50, 7) * 2 - 1)
    image = np.random.default_rng(0).integers(0, 256, (16, 16, 3), dtype=np.uint8)
    state, prompt = np.zeros(3, np.float32), "lift"
    replies = [
        Session(policy.eval(), "chunk").handle(
            {"eef_pos": state, key: image, "prompt": prompt, "reset": True, "episode_seed": 5}
        )["actions"]
        for key in ("image.agentview", "agentview_image")
    ]
    np.testing.assert_array_equal(*replies)
    with pytest.raises(RequestError, match=r"'image\.agentview' sent twice"):
        Session(policy, "chunk").handle(
            {"eef_pos": state, "image.agentview": image, "agentview_image": image, "prompt": prompt}
        )


def test_a_remote_sampler_reads_features_and_sends_the_cameras_a_server_announced() -> None:
    """A server started before cameras were features (or serve_lerobot's) announces `agentview_image`: the
    rollout gives `image.agentview`, which the sampler reads and sends under the announced name."""
    from vla.deploy.remote import RemoteSampler

    meta = {
        "mode": "sample",
        "horizon": 4,
        "action_dim": 2,
        "state_keys": {"robot0_eef_pos": 3},
        "inputs": {
            "robot0_eef_pos": {"shape": [3], "dtype": "float32"},
            "agentview_image": {"shape": ["H", "W", 3], "dtype": "uint8"},
        },
        "sampler": {"max_rows": 4, "max_chunks": 4, "max_request_bytes": 2**20},
        "action_bounds": {"low": [-1, -1], "high": [1, 1]},
    }
    remote = RemoteSampler.__new__(RemoteSampler)
    remote.url = "ws://old-server"
    remote._read_metadata(meta)
    assert remote.cameras == ["image.agentview"]
    assert remote.observation_keys == ["eef_pos", "image.agentview"]
    image = np.zeros((1, 16, 16, 3), np.uint8)
    request = remote._request({"eef_pos": np.zeros((1, 3)), "image.agentview": image})
    assert sorted(request) == ["agentview_image", "robot0_eef_pos"]
