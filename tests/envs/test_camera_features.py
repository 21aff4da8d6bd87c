"""Cameras becoming features (issue #40) must not move what is hashed: feature-cache keys, encoder specs
and checkpoint fingerprints, pinned here before the change."""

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
