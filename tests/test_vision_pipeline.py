"""Camera demos -> frozen encoder (cached or on the fly) -> GR00T head -> training steps -> rollout."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.conftest import fit_briefly
from tests.helpers import RunIf
from vla.checkpoint import load_policy, read_checkpoint
from vla.data.collect import CollectConfig, collect_demos
from vla.data.datamodule import DemoDataModule
from vla.envs import EnvConfig
from vla.eval.rollout import RolloutRunner, episode_seeds
from vla.inference.strategies import FixedChunk
from vla.lit_module import VLALitModule
from vla.models.encoders import build_encoder

KEYS = ["eef_pos", "gripper_qpos"]
HEAD = {
    "kind": "groot",
    "hidden_dim": 32,
    "num_layers": 2,
    "num_heads": 4,
    "output_dim": 32,
    "encoder_hidden_dim": 32,
    "vl_adapter_heads": 4,
    "num_future_tokens": 2,
}
ENCODER = {"kind": "tiny", "camera_keys": ["image.agentview"], "image_size": 32}


@pytest.fixture(scope="module")
def camera_demos(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("vision") / "Lift_cam.hdf5"
    env = EnvConfig(task="Lift", cameras=["agentview"], image_size=32)
    collect_demos(CollectConfig(env=env, num_demos=2, out_path=str(out)), progress=False)
    return out


def fit(
    dataset: Path, tmp_path: Path, cache_dir: str | None, steps: int = 3, encoder: dict = ENCODER
) -> tuple[VLALitModule, DemoDataModule]:
    dm = DemoDataModule(
        dataset_path=str(dataset),
        obs_keys=KEYS,
        horizon=8,
        num_demos=2,
        batch_size=16,
        val_fraction=0.0,
        feature_cache_dir=cache_dir,
    )
    module = VLALitModule(policy={"state_keys": KEYS, "horizon": 8, "head": HEAD, "encoder": encoder})
    fit_briefly(module, dm, tmp_path, steps)
    return module, dm


def test_cached_and_on_the_fly_training(camera_demos: Path, tmp_path: Path) -> None:
    cache = str(tmp_path / "cache")
    _, dm = fit(camera_demos, tmp_path, cache)
    assert dm.cache_hit is False
    batch = next(iter(dm.train_dataloader()))
    assert batch["obs"]["vl_tokens"].dim() == 3 and "image.agentview" not in batch["obs"]
    _, dm2 = fit(camera_demos, tmp_path, cache)
    assert dm2.cache_hit is True
    # on the fly: frames and instructions reach the encoder inside the training step
    module3, dm3 = fit(camera_demos, tmp_path, None)
    batch3 = next(iter(dm3.train_dataloader()))
    assert (
        batch3["obs"]["image.agentview"].dtype == torch.uint8
        and batch3["obs"]["instruction"][0] == "lift the red cube"
    )
    fresh = dict(build_encoder(ENCODER).named_parameters())  # seeded: the weights before any training
    for name, param in module3.policy.encoder.named_parameters():
        assert not param.requires_grad and param.grad is None, name
        torch.testing.assert_close(param, fresh[name], rtol=0, atol=0)


def test_vision_checkpoint_rolls_out(camera_demos: Path, tmp_path: Path) -> None:
    module, _ = fit(camera_demos, tmp_path, str(tmp_path / "cache"), steps=2)
    ckpt = tmp_path / "v.ckpt"
    module.trainer.save_checkpoint(ckpt)
    assert not any(k.startswith("policy.encoder.") for k in read_checkpoint(ckpt)["state_dict"])
    policy = load_policy(ckpt)
    runner = RolloutRunner(EnvConfig(task="Lift", cameras=["agentview"], image_size=32, max_steps=6))
    results, records = runner.run(policy, FixedChunk(h=4), episode_seeds("Lift", 1))
    runner.close()
    assert results[0].length == 6 and [r.step for r in records] == [0, 4]


def test_augmentation_on_the_fly_only(camera_demos: Path) -> None:
    from vla.data.augment import AugmentConfig, ImageAugment

    with pytest.raises(ValueError, match="feature_cache_dir=null"):
        DemoDataModule(dataset_path=str(camera_demos), augment={"crop_scale": 0.95})
    frame = torch.randint(0, 255, (32, 32, 3), dtype=torch.uint8)
    out = ImageAugment(AugmentConfig())(frame)
    assert out.shape == frame.shape and out.dtype == torch.uint8 and not torch.equal(out, frame)
    dm = DemoDataModule(
        dataset_path=str(camera_demos),
        obs_keys=KEYS,
        horizon=8,
        num_demos=2,
        val_fraction=0.5,
        feature_cache_dir=None,
        augment={"crop_scale": 0.9},
    )
    dm.setup()
    dm.attach_encoder(build_encoder(ENCODER))
    raw = dm.train_set.images["image.agentview"][0]
    assert not torch.equal(dm.train_set[0]["obs"]["image.agentview"], raw)  # training frames are augmented
    assert torch.equal(dm.val_set[0]["obs"]["image.agentview"], dm.val_set.images["image.agentview"][0])


@RunIf(mobilenet_weights=True)
def test_the_pretrained_mobilenet_pipeline_runs_end_to_end(camera_demos: Path, tmp_path: Path) -> None:
    """Pixels -> the pretrained ImageNet MobileNetV2 (cached) -> DiT head -> checkpoint -> rollout."""
    encoder = {
        "kind": "mobilenet",
        "camera_keys": ["image.agentview"],
        "image_size": 32,
        "max_text_tokens": 8,
    }
    module, dm = fit(camera_demos, tmp_path, str(tmp_path / "cache"), steps=2, encoder=encoder)
    assert dm.cache_hit is False and module.policy.encoder.spec()["pretrained"] is True
    ckpt = tmp_path / "m.ckpt"
    module.trainer.save_checkpoint(ckpt)
    policy = load_policy(ckpt)
    runner = RolloutRunner(EnvConfig(task="Lift", cameras=["agentview"], image_size=32, max_steps=5))
    results, _ = runner.run(policy, FixedChunk(h=4), episode_seeds("Lift", 1))
    runner.close()
    assert results[0].length == 5
