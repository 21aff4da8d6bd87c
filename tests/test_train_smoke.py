"""The whole job on tiny settings: collect, train one batch, roll out every strategy once."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import compose_train
from vla.train import train

ROOT = Path(__file__).resolve().parents[1]


def test_fast_dev_run_end_to_end(tmp_path: Path, lift_demos: Path) -> None:
    cfg = compose_train(
        ["debug=fast_dev_run", f"data.dataset_path={lift_demos}", "data.num_demos=4"], tmp_path
    )
    metrics = train(cfg)
    assert metrics["train/loss"] > 0
    for name in ("fixed", "fixed_h4"):
        assert 0.0 <= metrics[f"val/Lift/{name}/success_rate"] <= 1.0
        assert metrics[f"val/Lift/{name}/mean_length"] <= 20
        assert (
            f"val/Lift/{name}/mean_chunk_size" in metrics and f"val/Lift/{name}/ms_per_inference" in metrics
        )
    assert (
        metrics["val/Lift/fixed/mean_chunk_size"] == 16 and metrics["val/Lift/fixed_h4/mean_chunk_size"] == 4
    )
    assert "val/Lift/fixed_h4/vs_reference_p_value" in metrics
    out = tmp_path / "run" / "rollouts" / "epoch_000" / "Lift"
    for artifact in (
        "episodes.csv",
        "records.csv",
        "success.md",
        "success_bars.png",
        "success_vs_chunk_size.png",
    ):
        assert (out / artifact).stat().st_size > 0, artifact


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_every_strategy_inside_fit(tmp_path: Path, lift_demos: Path) -> None:
    """The callback runs one tiny episode per strategy inside trainer.fit: keys logged, artifacts written."""
    cfg = compose_train(
        [
            f"data.dataset_path={lift_demos}",
            "data.num_demos=4",
            "strategy=[all]",
            "trainer.max_epochs=1",
            "+trainer.limit_train_batches=1",
            "callbacks.rollout_eval.num_episodes=1",
            "callbacks.rollout_eval.max_steps=20",
            "callbacks.rollout_eval.video_episodes=1",
            "callbacks.rollout_eval.progress=false",
            "strategies.bid.num_samples=4",
            "strategies.aac.num_samples=4",
            "strategies.relative.num_samples=4",
            "logger=[csv,tensorboard]",
        ],
        tmp_path,
    )
    metrics = train(cfg)
    names = ["fixed", "fixed_h4", "ensemble", "ema", "bid", "aac", "rtc", "relative"]
    for name in names:
        assert f"val/Lift/{name}/success_rate" in metrics, name
    assert metrics["val/Lift/ensemble/mean_chunk_size"] == 1
    out = tmp_path / "run" / "rollouts" / "epoch_000" / "Lift"
    records = (out / "records.csv").read_text()
    assert all(f",{name}," in records for name in names)
    assert (out / "entropy_aac.png").exists()
    assert list((tmp_path / "run" / "tensorboard").rglob("events.out.tfevents.*"))
    videos = sorted(
        p.name for p in (tmp_path / "run" / "rollouts" / "epoch_000" / "videos" / "Lift").iterdir()
    )
    assert videos == [f"{name}_ep000.mp4" for name in sorted(names)]
    assert (tmp_path / "run" / "checkpoints" / "best_success.ckpt").exists()


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_train_script_cli(tmp_path: Path, lift_demos: Path) -> None:
    """scripts/train.py as a user runs it: Hydra CLI overrides, composed config printed."""
    env = dict(os.environ, VLA_ROOT=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "scripts/train.py", "--cfg", "job", "trainer.max_epochs=1", "data.num_demos=5"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    assert "max_epochs: 1" in out.stdout and "num_demos: 5" in out.stdout
    bad = subprocess.run(
        [sys.executable, "scripts/train.py", "trainer.max_epoch=1"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert bad.returncode != 0
    assert "max_epoch" in bad.stderr
