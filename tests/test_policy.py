from __future__ import annotations

from functools import partial
from pathlib import Path

import lightning as L
import pytest
import torch

from tests.conftest import F32_TOL
from vla.checkpoint import load_policy
from vla.data.datamodule import DemoDataModule
from vla.lit_module import VLALitModule
from vla.models.mlp_head import MLPHeadConfig
from vla.policy import FlowPolicy, PolicyConfig
from vla.types import DataSpec

SPEC = DataSpec({"a": 3, "b": 2}, action_dim=7)


def tiny_policy() -> FlowPolicy:
    torch.manual_seed(0)
    policy = FlowPolicy(
        PolicyConfig(state_keys=["a", "b"], horizon=8, head=MLPHeadConfig(hidden_dim=32)), SPEC
    )
    policy.fit_normalizers(torch.randn(100, 5), torch.rand(100, 7) * 2 - 1)
    return policy.eval()


def obs(batch: int) -> dict:
    g = torch.Generator().manual_seed(1)
    return {"a": torch.randn(batch, 3, generator=g), "b": torch.randn(batch, 2, generator=g)}


def test_sample_shapes_and_spaces() -> None:
    policy = tiny_policy()
    out = policy.sample_chunks(obs(3), num_samples=5, seeds=[1, 2, 3])
    assert out.normalized.shape == out.raw.shape == (3, 5, 8, 7)
    torch.testing.assert_close(policy.action_normalizer.unnormalize(out.normalized), out.raw)


def test_sampling_is_per_row_deterministic() -> None:
    """A row's samples depend on its seed alone, not on which other envs replan with it."""
    policy = tiny_policy()
    o = obs(3)
    full = policy.sample_chunks(o, 4, seeds=[7, 8, 9]).raw
    single = policy.sample_chunks({k: v[1:2] for k, v in o.items()}, 4, seeds=[8]).raw
    torch.testing.assert_close(full[1:2], single, **F32_TOL)  # a batch of 3 vs a batch of 1
    assert not torch.allclose(full[0], full[1])
    torch.testing.assert_close(policy.sample_chunks(o, 4, seeds=[7, 8, 9]).raw, full)


def test_bad_observations_name_the_key() -> None:
    policy = tiny_policy()
    with pytest.raises(ValueError, match="'b'"):
        policy.sample_chunks({"a": torch.zeros(2, 3)})
    with pytest.raises(ValueError, match=r"'a'.*\(2, 4\)"):
        policy.sample_chunks({"a": torch.zeros(2, 4), "b": torch.zeros(2, 2)})
    with pytest.raises(ValueError, match="num_samples"):
        policy.sample_chunks(obs(2), num_samples=0)
    with pytest.raises(ValueError, match="not in the data"):
        FlowPolicy(PolicyConfig(state_keys=["zz"]), SPEC)


def test_loss_falls_on_real_demos_and_checkpoint_round_trips(lift_demos: Path, tmp_path: Path) -> None:
    keys = ["eef_pos", "gripper_qpos", "object_state"]
    dm = DemoDataModule(
        dataset_path=str(lift_demos), obs_keys=keys, horizon=8, num_demos=4, batch_size=32, val_fraction=0.25
    )
    module = VLALitModule(
        policy={"state_keys": keys, "horizon": 8, "head": {"hidden_dim": 256}},
        optimizer=partial(torch.optim.AdamW, lr=2e-3),
    )
    trainer = L.Trainer(
        max_epochs=40,
        logger=False,
        enable_progress_bar=False,
        enable_checkpointing=False,
        default_root_dir=tmp_path,
        num_sanity_val_steps=0,
        check_val_every_n_epoch=100,
    )
    dm.setup()
    batch = next(iter(dm.train_dataloader()))
    module.trainer = trainer  # setup() finds the datamodule through the trainer
    trainer.datamodule = dm
    module.setup("fit")

    def loss() -> float:  # the same noise and flow times before and after training
        return (
            sum(
                module.policy.compute_loss(batch, generator=torch.Generator().manual_seed(s)).item()
                for s in range(4)
            )
            / 4
        )

    before = loss()
    trainer.fit(module, datamodule=dm)
    after = loss()
    assert after < 0.6 * before, (before, after)

    ckpt = tmp_path / "m.ckpt"
    trainer.save_checkpoint(ckpt)
    policy = load_policy(ckpt)
    sample_obs = {k: batch["obs"][k][:2] for k in keys}
    torch.testing.assert_close(
        policy.sample_chunks(sample_obs, 3, seeds=[1, 2]).raw,
        module.policy.sample_chunks(sample_obs, 3, seeds=[1, 2]).raw,
    )
    torch.testing.assert_close(policy.action_normalizer.scale, module.policy.action_normalizer.scale)
    # what strategies calibrated on the demos travels in the checkpoint, not in the weights
    assert policy.strategy_metadata == module.policy.strategy_metadata
    assert policy.strategy_metadata["aac_alpha"] > 0 and "aac_alpha" not in dict(policy.state_dict())
