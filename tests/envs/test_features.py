"""Each env kind declares its features (issue #40): the canonical names policies read and the simulator's raw
key of each. A policy saved before features (raw keys) loads mapped; the rollout, the data module and the
server translate at their boundaries; run identities hash features under their raw keys, as before."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import compose_train

# config.json as save_pretrained wrote it at 8651a9e, before features (a .ckpt's `vla` entry is the same
# payload without format and type): the policy names the simulator's keys
OLD_PAYLOAD = {
    "format": "vla.pretrained/1",
    "policy": {
        "embodiment_id": 0,
        "encoder": None,
        "head": {"dropout": 0.0, "hidden_dim": 32, "kind": "mlp", "num_layers": 3, "time_dim": 64},
        "horizon": 8,
        "norm_mode": "min_max",
        "num_inference_steps": 4,
        "state_keys": ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object-state"],
    },
    "spec": {
        "action_dim": 7,
        "state_dims": {
            "object-state": 10,
            "robot0_eef_pos": 3,
            "robot0_eef_quat": 4,
            "robot0_gripper_qpos": 2,
        },
    },
    "strategy_metadata": {"aac_alpha": 0.5},
    "type": "vla_flow_policy",
}
CANONICAL = ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]
DIMS = {"eef_pos": 3, "eef_quat": 4, "gripper_qpos": 2, "object_state": 10}


def reference_policy():
    """The policy OLD_PAYLOAD describes, built under canonical names, with random weights."""
    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    cfg = PolicyConfig(state_keys=CANONICAL, horizon=8, head=MLPHeadConfig(hidden_dim=32))
    policy = FlowPolicy(cfg, DataSpec(dict(DIMS), 7))
    policy.fit_normalizers(torch.randn(100, 19), torch.rand(100, 7) * 2 - 1)
    return policy.eval()


def write_old_files(policy, root: Path) -> tuple[Path, Path]:
    """A pretrained dir and a .ckpt holding `policy`'s weights under OLD_PAYLOAD, as the old code wrote them."""
    from safetensors.torch import save_file

    from vla.persist.pretrained import normalizer_stats

    folder = root / "old_pretrained"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps(OLD_PAYLOAD, indent=1, sort_keys=True) + "\n")
    state = {k: v.detach().contiguous() for k, v in policy.state_dict().items()}
    save_file(state, str(folder / "model.safetensors"), metadata={"format": "vla.pretrained/1"})
    save_file(
        normalizer_stats(policy),
        str(folder / "normalizer.safetensors"),
        metadata={"format": "vla.pretrained/1"},
    )
    entry = {k: v for k, v in copy.deepcopy(OLD_PAYLOAD).items() if k not in ("format", "type")}
    ckpt = root / "old.ckpt"
    torch.save({"state_dict": {f"policy.{k}": v for k, v in state.items()}, "vla": entry}, ckpt)
    return folder, ckpt


def test_a_policy_saved_before_features_loads_under_canonical_names(tmp_path: Path) -> None:
    from vla.persist.checkpoint import policy_fingerprint
    from vla.persist.load import load_any

    policy = reference_policy()
    folder, ckpt = write_old_files(policy, tmp_path)
    before = {p: policy_fingerprint(p) for p in (folder, ckpt)}
    rng = np.random.default_rng(0)
    obs = {k: rng.normal(size=(2, d)).astype(np.float32) for k, d in DIMS.items()}
    want = policy.sample_chunks(obs, 3, seeds=[1, 2]).raw
    for source in (folder, ckpt):
        loaded = load_any(source)
        assert loaded.cfg.state_keys == CANONICAL and list(loaded.state_dims) == CANONICAL
        assert loaded.spec.state_dims == DIMS and loaded.strategy_metadata == {"aac_alpha": 0.5}
        assert torch.equal(loaded.sample_chunks(obs, 3, seeds=[1, 2]).raw, want)
        assert policy_fingerprint(source) == before[source]  # read, never rewritten: its evaluation key holds


def test_a_checkpoint_saved_now_has_the_fingerprint_of_the_same_one_saved_before(tmp_path: Path) -> None:
    """Its evaluation key stands on it: records carried to a fresh clone whose checkpoint was retrained to
    the same weights resume there, also when the retraining wrote canonical names."""
    from vla.persist.checkpoint import policy_fingerprint
    from vla.persist.payload import policy_payload

    policy = reference_policy()
    _, old = write_old_files(policy, tmp_path)
    new = tmp_path / "new.ckpt"
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    payload = policy_payload(policy)
    payload["strategy_metadata"] = {"aac_alpha": 0.5}
    assert payload["policy"]["state_keys"] == CANONICAL
    torch.save({"state_dict": state, "vla": payload}, new)
    assert policy_fingerprint(new) == policy_fingerprint(old)


def test_each_kind_declares_its_features_and_an_observation_is_translated() -> None:
    from vla.envs import LiberoConfig, RobosuiteConfig
    from vla.envs.features import KIND_FEATURES, canonical_name, raw_key, recorded_names

    assert RobosuiteConfig.features()["object_state"].raw == "object-state"
    assert LiberoConfig.features()["eef_axisangle"].raw == "robot0_eef_axisangle"
    assert "eef_axisangle" not in RobosuiteConfig.features()
    assert set(KIND_FEATURES) == {"robosuite", "libero"}
    raw = {"robot0_eef_pos": 1, "object-state": 2, "cube_pos": 3, "agentview_image": 4}
    assert RobosuiteConfig.observe(raw) == {
        "eef_pos": 1,
        "object_state": 2,
        "cube_pos": 3,
        "image.agentview": 4,
    }
    assert (
        canonical_name("robot0_gripper_qpos") == "gripper_qpos"
        and raw_key("gripper_qpos") == "robot0_gripper_qpos"
    )
    assert canonical_name("a") == "a" == raw_key("a")  # names no kind declares are their own
    assert recorded_names(CANONICAL) == OLD_PAYLOAD["policy"]["state_keys"]


def test_configs_that_name_raw_keys_are_refused_naming_the_feature() -> None:
    from vla.data.datamodule import DataConfig
    from vla.envs.gym import VLAEnv
    from vla.policy import PolicyConfig

    with pytest.raises(
        ValueError, match=r"'model\.policy\.state_keys' names the simulator's key\(s\) \['robot0_eef_pos'\]"
    ):
        PolicyConfig(state_keys=["robot0_eef_pos", "gripper_qpos"])
    with pytest.raises(ValueError, match=r"'data\.obs_keys' .*\['object-state'\].*here \['object_state'\]"):
        DataConfig(obs_keys=["object-state"])
    with pytest.raises(ValueError, match=r"VLAEnv\.state_keys"):
        VLAEnv("Lift", state_keys=("robot0_eef_pos",))


def test_a_rollout_refuses_a_feature_its_kind_does_not_give() -> None:
    """A LIBERO policy (it reads eef_axisangle) on a robosuite task: refused before its first step, with
    the key, the kind and the kind's features named."""
    from vla.envs import RobosuiteConfig
    from vla.eval.rollout import RolloutRunner
    from vla.inference.strategies import FixedChunk
    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    cfg = PolicyConfig(state_keys=["eef_pos", "eef_axisangle"], horizon=8, head=MLPHeadConfig(hidden_dim=16))
    policy = FlowPolicy(cfg, DataSpec({"eef_pos": 3, "eef_axisangle": 3}, 7))
    runner = RolloutRunner(RobosuiteConfig(task="Lift", max_steps=5), num_envs=1)
    message = (
        r"feature 'eef_axisangle', which env kind 'robosuite' does not give; kind\(s\) \['libero'\] have it: "
        r"its features are \['eef_pos', 'eef_quat', .*'object_state'\]"
    )
    try:
        with pytest.raises(ValueError, match=message):
            runner.run(policy, FixedChunk(h=8), [0])
    finally:
        runner.close()


def test_the_server_takes_raw_keys_from_clients_as_before() -> None:
    from vla.deploy.session import RequestError, Session
    from vla.inference.strategies import FixedChunk

    session = Session(reference_policy(), "strategy", lambda: FixedChunk(h=8))
    rng = np.random.default_rng(0)
    canonical = {k: rng.normal(size=d).astype(np.float32) for k, d in DIMS.items()}
    raw = {OLD_PAYLOAD["policy"]["state_keys"][i]: v for i, v in enumerate(canonical.values())}
    for request in (canonical, raw):
        obs = session.observation(request)
        assert sorted(obs) == sorted(DIMS) and all(np.array_equal(obs[k][0], canonical[k]) for k in DIMS)
    with pytest.raises(
        RequestError, match=r"'eef_pos' sent twice: as 'eef_pos' and as its raw key 'robot0_eef_pos'"
    ):
        session.observation({**canonical, "robot0_eef_pos": canonical["eef_pos"]})


@pytest.mark.parametrize(
    ("overrides", "digest"),
    [
        (["experiment=libero_spatial"], "a1d40e412589d359728ea944883b58b66c4f5329fa36a7b94946e2e15df6da72"),
        (["experiment=lift_vision"], "57d316674cfe35f2a808bd3a13d751433a5f74f2d08fd28a5a94b1e61b828f61"),
    ],
)
def test_a_run_that_names_state_keys_keeps_its_identity(
    overrides: list[str], digest: str, tmp_path: Path
) -> None:
    """Digests computed at 8651a9e, when these experiments named raw keys in model.policy.state_keys and
    data.obs_keys: `ckpt_path=last` still finds the runs saved then."""
    from vla.train import _run_identity
    from vla.utils.fingerprint import digest_json

    cfg = compose_train(overrides, tmp_path)
    assert cfg.model.policy.state_keys[0] == "eef_pos"
    assert digest_json(_run_identity(cfg)) == digest
