"""Every strategy through 2 spawned env workers on Lift: chunk sizes recorded, AAC's vary in an episode."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pytest
import torch

from tests.conftest import fit_briefly
from vla.data.datamodule import DemoDataModule
from vla.envs import EnvConfig
from vla.eval.evaluation import StrategyEvaluator
from vla.eval.rollout_config import RolloutConfig
from vla.inference.strategies import (
    AdaptiveChunking,
    BidirectionalDecoding,
    EMABlend,
    FixedChunk,
    InpaintingRTC,
    TemporalEnsembling,
)
from vla.lit_module import VLALitModule

KEYS = ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_every_strategy_with_two_workers(lift_demos: Path, tmp_path: Path) -> None:
    dm = DemoDataModule(dataset_path=str(lift_demos), obs_keys=KEYS, horizon=16, num_demos=4, batch_size=64)
    module = VLALitModule(
        policy={"state_keys": KEYS, "head": {"hidden_dim": 64}}, optimizer=partial(torch.optim.AdamW, lr=1e-3)
    )
    fit_briefly(module, dm, tmp_path, 40)
    strategies = {
        "fixed": FixedChunk(16),
        "fixed_h4": FixedChunk(4),
        "ensemble": TemporalEnsembling(),
        "ema": EMABlend(h=8),
        "bid": BidirectionalDecoding(h=8, num_samples=6),
        "aac": AdaptiveChunking(num_samples=10),
        "rtc": InpaintingRTC(h=8, delay=2),
    }
    evaluator = StrategyEvaluator(
        [EnvConfig(task="Lift", max_steps=40)], strategies, RolloutConfig(2, num_envs=2, subprocess=True)
    )
    try:
        ev = evaluator.run(module.policy.eval(), progress=False)["Lift"]
    finally:
        evaluator.close()
    for name in strategies:
        assert ev.summary[name]["episodes"] == 2
        assert ev.records[name], name
    assert {r.chunk_size for r in ev.records["fixed_h4"]} == {4}
    assert {r.chunk_size for r in ev.records["ensemble"]} == {1}
    aac = ev.records["aac"]
    sizes = {episode: {r.chunk_size for r in aac if r.episode == episode} for episode in (0, 1)}
    assert any(len(s) > 1 for s in sizes.values()), sizes  # h* changes within an episode
    assert all(2 <= r.chunk_size <= 16 for r in aac)
