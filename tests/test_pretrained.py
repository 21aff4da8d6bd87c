"""Pretrained directories (config.json, model.safetensors, normalizer.safetensors): a round trip that
samples the same chunks, clear errors for what is missing or inconsistent, and no pickle on the way in."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest
import torch

from tests.helpers import tiny_flow_policy
from vla.policy import FlowPolicy
from vla.pretrained import PretrainedError, from_pretrained, load_any, save_pretrained


def tiny_policy() -> FlowPolicy:
    return tiny_flow_policy({"aac_alpha": 2.5})


OBS = {"a": torch.randn(2, 3), "b": torch.randn(2, 2)}


def test_round_trip_samples_the_same_chunks(tmp_path: Path) -> None:
    policy = tiny_policy()
    out = save_pretrained(policy, tmp_path / "policy")
    assert sorted(p.name for p in out.iterdir()) == [
        ".vla-output.json",
        "config.json",
        "model.safetensors",
        "normalizer.safetensors",
    ]
    config = json.loads((out / "config.json").read_text())
    assert config["format"] == "vla.pretrained/1" and config["policy"]["horizon"] == 8
    loaded = load_any(out)
    assert loaded.strategy_metadata == {"aac_alpha": 2.5} and not loaded.training
    expected = policy.sample_chunks(OBS, 4, seeds=[1, 2]).raw
    assert torch.equal(loaded.sample_chunks(OBS, 4, seeds=[1, 2]).raw, expected)
    save_pretrained(
        tiny_policy(), out, overwrite=True
    )  # overwriting leaves one complete directory, no temporaries
    assert [p.name for p in tmp_path.iterdir()] == ["policy"]


def test_missing_and_inconsistent_files_are_named(tmp_path: Path) -> None:
    from safetensors.torch import load_file, save_file

    out = save_pretrained(tiny_policy(), tmp_path / "policy")
    stats = load_file(out / "normalizer.safetensors")
    stats["action_normalizer.scale"] = stats["action_normalizer.scale"] * 2
    save_file(stats, out / "normalizer.safetensors")
    with pytest.raises(PretrainedError, match=r"action_normalizer\.scale disagrees"):
        from_pretrained(out)

    weights = load_file(out / "model.safetensors")
    weights.pop(next(k for k in weights if k.startswith("head.")))
    save_file(weights, out / "model.safetensors")
    with pytest.raises(PretrainedError, match="do not match the config: missing"):
        from_pretrained(out)

    (out / "config.json").write_text("{not json")
    with pytest.raises(PretrainedError, match=r"config.json: not JSON"):
        from_pretrained(out)
    (out / "normalizer.safetensors").unlink()
    with pytest.raises(PretrainedError, match=r"no normalizer\.safetensors"):
        from_pretrained(out)


def test_a_pickle_in_place_of_the_weights_is_refused_unread(tmp_path: Path) -> None:
    out = save_pretrained(tiny_policy(), tmp_path / "policy")
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (Path.touch, (marker,))

    (out / "model.safetensors").write_bytes(pickle.dumps(Payload()))
    with pytest.raises(PretrainedError, match="unreadable safetensors"):
        from_pretrained(out)
    assert not marker.exists()
