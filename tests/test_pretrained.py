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


def test_a_hub_id_loads_from_the_offline_cache_pinned_to_a_revision(tmp_path: Path, monkeypatch) -> None:
    """`from_pretrained("user/repo")` as LeRobot does it: hf_hub_download of the three files, from the
    cache only when offline; a revision pins the snapshot, and a repo not in the cache is named."""
    import shutil

    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    policy = tiny_policy()
    saved = save_pretrained(policy, tmp_path / "saved")
    cache = tmp_path / "hub"
    repo = cache / "models--someone--tiny-vla"
    old, new = "a" * 40, "b" * 40
    for commit in (old, new):
        shutil.copytree(saved, repo / "snapshots" / commit, ignore=shutil.ignore_patterns(".vla-output.json"))
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(new)
    with torch.no_grad():  # the old revision's weights differ: the pin must pick them
        w = repo / "snapshots" / old
        other = from_pretrained(w)
        for p in other.parameters():
            p.add_(1.0)
    save_pretrained(other, tmp_path / "other")
    shutil.copy(tmp_path / "other" / "model.safetensors", repo / "snapshots" / old / "model.safetensors")
    obs = {"a": torch.zeros(1, 3), "b": torch.zeros(1, 2)}
    expected = policy.sample_chunks(obs, 2, seeds=[0]).raw
    loaded = from_pretrained("someone/tiny-vla", cache_dir=cache)
    torch.testing.assert_close(loaded.sample_chunks(obs, 2, seeds=[0]).raw, expected)
    pinned = from_pretrained("someone/tiny-vla", revision=old, cache_dir=cache)
    assert not torch.allclose(pinned.sample_chunks(obs, 2, seeds=[0]).raw, expected)
    with pytest.raises(PretrainedError, match=r"someone/absent: neither a local directory nor a hub repo"):
        from_pretrained("someone/absent", cache_dir=cache)
