"""vla.persist: every loader takes a .ckpt, a pretrained directory or a hub id (load_any), and every
format is checked the same way (encoder drift, strategy metadata)."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.helpers import tiny_flow_policy
from vla.checkpoint import CheckpointError, load_policy
from vla.data.hdf5 import Episode, write_dataset
from vla.inference.strategies import BidirectionalDecoding
from vla.pretrained import PretrainedError, from_pretrained, load_any, save_pretrained

OBS = {"a": torch.randn(2, 3), "b": torch.randn(2, 2)}
HUB_ID = "someone/tiny-vla"


def chunks(policy) -> torch.Tensor:
    return policy.sample_chunks(OBS, 3, seeds=[4, 5]).raw


@pytest.fixture
def saved(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """(the policy, its pretrained directory, a hub id whose offline cache holds the same files)."""
    from huggingface_hub import constants

    policy = tiny_flow_policy({"aac_alpha": 1.5})
    folder = save_pretrained(policy, tmp_path / "pretrained")
    cache = tmp_path / "hub"
    repo = cache / "models--someone--tiny-vla"
    shutil.copytree(
        folder, repo / "snapshots" / ("c" * 40), ignore=shutil.ignore_patterns(".vla-output.json")
    )
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text("c" * 40)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    return policy, folder, HUB_ID


class OneObservation:
    """Stands in for the simulator: bench_policy takes one observation of it, and the policy is the test."""

    instruction = "lift the cube"

    def reset(self, seed: int) -> dict:
        return {"robot0_eef_pos": np.zeros(3, np.float32)}

    def close(self) -> None:
        pass


def test_the_bench_loads_a_pretrained_dir_and_a_hub_id(saved, monkeypatch: pytest.MonkeyPatch) -> None:
    from vla.envs import make
    from vla.eval.bench import bench_policy

    monkeypatch.setattr(make, "make_env", lambda cfg: OneObservation())
    policy, folder, hub_id = saved
    for source in (str(folder), hub_id):
        loaded, obs, what = bench_policy(ckpt=source)
        assert what == f"checkpoint {source}" and "instruction" in obs
        assert torch.equal(chunks(loaded), chunks(policy)), source


def test_the_entropy_probe_loads_a_pretrained_dir_and_a_hub_id(saved, tmp_path: Path) -> None:
    from vla.eval.entropy_probe import run_probe

    policy, folder, hub_id = saved
    ckpt = _checkpoint(policy, tmp_path / "last.ckpt", {**policy.export_config(), "strategy_metadata": {}})
    rng = np.random.default_rng(0)
    length = 20
    actions = np.clip(rng.normal(size=(length, 7)), -1, 1).astype(np.float32)
    obs = {k: rng.normal(size=(length, n)).astype(np.float32) for k, n in (("a", 3), ("b", 2))}
    episode = Episode(obs, actions, np.zeros(length), np.zeros(length), np.zeros((length, 2)))
    write_dataset(tmp_path / "demos.hdf5", [episode], env_args={})
    out = run_probe(
        {"ckpt": str(ckpt), "dir": str(folder), "hub": hub_id},
        str(tmp_path / "demos.hdf5"),
        num_states=4,
        num_samples=3,
        flow_steps=(2,),
        progress=False,
    )
    rows = {row["checkpoint"]: row for row in out["rows"] if row["phase"] == "all"}
    assert sorted(rows) == ["ckpt", "dir", "hub"]
    assert rows["dir"]["entropy"] == rows["hub"]["entropy"] == rows["ckpt"]["entropy"]  # the same weights


def test_bid_takes_its_weak_policy_from_a_pretrained_dir_or_a_hub_id(saved) -> None:
    policy, folder, hub_id = saved
    for source in (str(folder), hub_id):
        bid = BidirectionalDecoding(weak_checkpoint=source)
        bid.start(1)
        assert bid.weak_policy is not None and bid.samples_per_replan == 2 * bid.num_samples, source
        assert torch.equal(chunks(bid.weak_policy), chunks(policy))
    # next to a hub-id checkpoint, evaluate.yaml's default weak.ckpt is a file not written: no hub lookup
    bid = BidirectionalDecoding(weak_checkpoint="someone/weak.ckpt")
    with pytest.warns(UserWarning, match=r"WITHOUT a weak policy \(someone/weak\.ckpt does not exist"):
        bid.start(1)
    assert bid.weak_policy is None


def test_a_checkpoint_path_not_written_yet_is_named_not_looked_up_on_the_hub(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"checkpoint runs/last\.ckpt does not exist"):
        load_any("runs/last.ckpt")


def _checkpoint(policy, path: Path, payload: dict) -> Path:
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"vla": payload, "state_dict": state}, path)
    return path


def _with_encoder():
    from vla.models.encoders import build_encoder
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec
    from vla.utils.config import build_dataclass

    head = {"kind": "groot", "hidden_dim": 32, "num_layers": 1, "num_heads": 4, "output_dim": 32}
    head |= {"encoder_hidden_dim": 32, "vl_adapter_heads": 4, "num_future_tokens": 2}
    encoder = {"kind": "tiny", "camera_keys": ["image.agentview"], "image_size": 32, "tiny_layers": 1}
    cfg = build_dataclass(
        PolicyConfig, {"state_keys": ["a"], "horizon": 8, "head": head, "encoder": encoder}, "p"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the tiny encoder says its weights are random
        policy = FlowPolicy(cfg, DataSpec({"a": 3}, 7), encoder=build_encoder(cfg.encoder))
    policy.fit_normalizers(torch.randn(50, 3), torch.rand(50, 7) * 2 - 1)
    return policy.eval()


def test_encoder_drift_is_warned_about_for_every_format(tmp_path: Path) -> None:
    """A frozen encoder rebuilt from the config that is not the one the weights were trained with (here:
    its saved spec names another model folder) is warned about for a pretrained dir as for a .ckpt."""
    policy = _with_encoder()
    folder = save_pretrained(policy, tmp_path / "pretrained")
    config = json.loads((folder / "config.json").read_text())
    config["encoder_spec"]["model"] = "an/older-folder"
    (folder / "config.json").write_text(json.dumps(config))
    payload = {k: v for k, v in config.items() if k not in ("format", "type")}
    ckpt = _checkpoint(policy, tmp_path / "last.ckpt", payload)
    for load, source in ((from_pretrained, folder), (load_policy, ckpt)):
        with pytest.warns(UserWarning, match=r"frozen encoder rebuilt from the saved config differs"):
            load(source)


def test_strategy_metadata_is_checked_alike_for_every_format(tmp_path: Path) -> None:
    policy = tiny_flow_policy()
    folder = save_pretrained(policy, tmp_path / "pretrained")
    config = json.loads((folder / "config.json").read_text())
    config["strategy_metadata"] = [1.5]
    (folder / "config.json").write_text(json.dumps(config))
    ckpt = _checkpoint(policy, tmp_path / "last.ckpt", {**policy.export_config(), "strategy_metadata": [1.5]})
    match = r"strategy_metadata must be a mapping \(a JSON object\), got list"
    with pytest.raises(PretrainedError, match=match):
        from_pretrained(folder)
    with pytest.raises(CheckpointError, match=match):
        load_policy(ckpt)
