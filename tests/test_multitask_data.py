"""Several tasks in one data module: per-task collection, widths padded, instructions per task, rollouts."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import fit_briefly
from vla.data.collect import CollectConfig
from vla.data.datamodule import DemoDataModule
from vla.envs import EnvConfig
from vla.eval.evaluation import StrategyEvaluator
from vla.eval.rollout_config import RolloutConfig
from vla.inference.strategies import FixedChunk
from vla.lit_module import VLALitModule

KEYS = ["eef_pos", "gripper_qpos", "object_state"]


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_two_tasks_train_and_roll_out(tmp_path: Path) -> None:
    dm = DemoDataModule(
        dataset_path=str(tmp_path / "{task}.hdf5"),
        tasks=["Lift", "Stack"],
        obs_keys=KEYS,
        horizon=8,
        num_demos=2,
        batch_size=64,
        val_fraction=0.0,
        collect=CollectConfig(env=EnvConfig(task="Lift")),
    )
    dm.prepare_data()
    assert (tmp_path / "Lift.hdf5").exists() and (tmp_path / "Stack.hdf5").exists()
    module = VLALitModule(
        policy={
            "state_keys": KEYS,
            "horizon": 8,
            "head": {"hidden_dim": 32},
            "encoder": {"kind": "text", "max_text_tokens": 8},
        }
    )  # language via MiniLM
    fit_briefly(module, dm, tmp_path, 3)
    assert dm.cache_hit is False and dm.train_set[0]["obs"]["vl_tokens"].shape == (8, 384)
    widths = {"Lift": 10, "Stack": 23}  # robosuite's object-state sizes
    assert dm.spec.state_dims["object_state"] == max(widths.values())
    instructions = {
        item["obs"]["instruction"] for item in (dm.train_set[i] for i in range(len(dm.train_set)))
    }
    assert instructions == {"lift the red cube", "stack the red cube on the green cube"}
    evaluator = StrategyEvaluator(
        [EnvConfig(task=t, max_steps=5) for t in widths], {"fixed": FixedChunk(4)}, RolloutConfig(1)
    )
    try:
        ev = evaluator.run(module.policy.eval(), progress=False)
    finally:
        evaluator.close()
    assert {task: ev[task].summary["fixed"]["mean_length"] for task in ev} == {"Lift": 5.0, "Stack": 5.0}


def test_language_only_encoder_conditions_a_low_dim_policy(tmp_path: Path) -> None:
    """The real MiniLM (kind=text, no cameras): instructions change the tokens; the features are cached."""
    import torch

    from vla.models.encoders import build_encoder

    encoder = build_encoder({"kind": "text", "max_text_tokens": 8})
    assert encoder.camera_keys == [] and encoder.out_dim == 384
    out = encoder({}, ["lift the red cube", "open the door"])
    assert out.tokens.shape == (2, 8, 384) and out.mask.any(dim=1).all()
    assert not torch.allclose(out.tokens[0], out.tokens[1])
    assert not any(p.requires_grad for p in encoder.parameters())
