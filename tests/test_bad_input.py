"""Bad data and bad config get a clear error that names the file, demo, field or key, and what was
expected; nothing already written is lost."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from tests.conftest import compose_train
from tests.test_evaluate import compose_eval
from vla.data.collect import CollectConfig, collect_demos
from vla.data.datamodule import DemoDataModule
from vla.data.hdf5 import DatasetError, read_dataset
from vla.envs import EnvConfig
from vla.evaluate import evaluate
from vla.train import build
from vla.utils.cli import check_group_choices

ROOT = Path(__file__).resolve().parents[1]
KEYS = ["eef_pos", "gripper_qpos", "object_state"]


@pytest.fixture
def demos(lift_demos: Path, tmp_path: Path) -> Path:
    """A private copy of the four Lift demos, to damage."""
    return Path(shutil.copy(lift_demos, tmp_path / "Lift.hdf5"))


def setup_data(path: Path, **kw) -> DemoDataModule:
    dm = DemoDataModule(dataset_path=str(path), obs_keys=KEYS, horizon=8, num_demos=4, **kw)
    dm.setup()
    return dm


def test_actions_outside_the_controller_range_are_refused(demos: Path) -> None:
    with h5py.File(demos, "r+") as f:
        f["data/demo_0/actions"][5, 2] = 49.9
    with pytest.raises(
        DatasetError, match=r"Lift\.hdf5:data/demo_0/actions leave the controller range.*49\.9.*step 5"
    ):
        setup_data(demos)
    assert setup_data(demos, action_limit=None).spec.action_dim == 7  # other units: the check can be off


def test_non_finite_values_fail_in_the_data_module(demos: Path) -> None:
    with h5py.File(demos, "r+") as f:
        f["data/demo_1/actions"][3, 0] = np.nan
    with pytest.raises(DatasetError, match=r"Lift\.hdf5:data/demo_1/actions has non-finite values.*step 3"):
        setup_data(demos)  # before the policy's normalizers or AAC's alpha calibration see it
    with h5py.File(demos, "r+") as f:
        f["data/demo_1/actions"][3, 0] = 0.0
        f["data/demo_2/obs/object-state"][0, 1] = np.inf
    with pytest.raises(DatasetError, match=r"demo_2/obs/object-state has non-finite values"):
        setup_data(demos)


def test_a_missing_dataset_names_the_demo(demos: Path) -> None:
    with h5py.File(demos, "r+") as f:
        del f["data/demo_0/actions"]
    with pytest.raises(DatasetError, match=r"Lift\.hdf5:/data/demo_0 has no 'actions'"):
        read_dataset(demos)


def test_fields_of_different_lengths_name_file_and_demo(demos: Path) -> None:
    with h5py.File(demos, "r+") as f:
        rewards = f["data/demo_3/rewards"][()]
        del f["data/demo_3/rewards"]
        f["data/demo_3/rewards"] = rewards[:-5]
    with pytest.raises(DatasetError, match=r"Lift\.hdf5:/data/demo_3: episode field 'rewards' has length"):
        read_dataset(demos)


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_unreadable_hdf5_names_the_file(demos: Path, damage: str) -> None:
    data = demos.read_bytes()
    demos.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"\x00garbage" * 100)
    with pytest.raises(DatasetError, match=r"Lift\.hdf5: not a readable HDF5 file"):
        setup_data(demos)


def test_a_damaged_shard_is_collected_again(tmp_path: Path) -> None:
    out = tmp_path / "Lift.hdf5"
    cfg = CollectConfig(env=EnvConfig(task="Lift"), num_demos=2, out_path=str(out))
    collect_demos(cfg, progress=False)
    first = read_dataset(out)
    shard = sorted((tmp_path / "Lift.hdf5.parts").glob("ep_*.hdf5"))[1]
    shard.write_bytes(shard.read_bytes()[:300])  # a truncated shard
    out.unlink()
    collect_demos(cfg, progress=False)
    again = read_dataset(out)
    assert len(again) == 2
    for a, b in zip(first, again, strict=True):  # re-collected from its seed: the same demo
        np.testing.assert_array_equal(a.actions, b.actions)


def test_typed_config_fields_name_the_key(lift_demos: Path, tmp_path: Path) -> None:
    cfg = compose_train([f"data.dataset_path={lift_demos}", "data.num_demos=abc"], tmp_path)
    with pytest.raises(ValueError, match=r"config 'data.num_demos' must be int, got 'abc' \(str\)"):
        build(cfg.data, "data")
    cfg = compose_train(["model.optimizer.lr=fast"], tmp_path)
    with pytest.raises(ValueError, match=r"config 'model.optimizer' could not be built: .*str"):
        build(cfg.model, "model")
    cfg = compose_train(["data.collect.workers=0.5"], tmp_path)
    with pytest.raises(ValueError, match=r"'data.collect.workers' must be int, got 0.5"):
        build(cfg.data, "data")


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("num_episodes=2.5", r"num_episodes must be a whole number >= 1, got 2.5"),
        ("num_episodes=0", r"num_episodes must be a whole number >= 1, got 0"),
        ("num_envs=-1", r"num_envs must be a whole number >= 1, got -1"),
        ("max_steps=0", r"max_steps must be a whole number >= 1, got 0"),
    ],
)
def test_zero_and_fractional_counts_fail_before_rollouts(
    tiny_checkpoint: Path, tmp_path: Path, override: str, match: str
) -> None:
    cfg = compose_eval(
        [f"ckpt_path={tiny_checkpoint}", f"output_dir={tmp_path}", "strategy=[fixed]", override]
    )
    with pytest.raises(ValueError, match=match):
        evaluate(cfg)
    assert not (tmp_path / "partial").exists()  # refused before any rollout started


def test_unknown_strategy_lists_the_valid_ones() -> None:
    for overrides in (["strategy=nope"], ["strategy=[fixed,nope]"], ["-m", "strategy=fixed,nope"]):
        with pytest.raises(SystemExit, match=r"unknown strategy \['nope'\]: choose from aac, .*fixed,.*rtc"):
            check_group_choices(overrides)
    check_group_choices(["strategy=[fixed,aac]", "model=groot_small", "data.num_demos=3", "+x=1"])
    with pytest.raises(SystemExit, match=r"unknown model/encoder \['nope'\]: choose from .*tiny"):
        check_group_choices(["model/encoder=nope"])


def test_unknown_strategy_from_the_command_line() -> None:
    out = subprocess.run(
        [sys.executable, "scripts/evaluate.py", "ckpt_path=x.ckpt", "strategy=[fixed,nope]"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode != 0 and "unknown strategy ['nope']: choose from aac" in out.stderr, out.stderr


@pytest.mark.slow  # an integration run (make test-slow / test-all); its contract has a fast test in make test
def test_ctrl_c_during_collection_prints_one_line_and_keeps_the_demos(tmp_path: Path) -> None:
    out = tmp_path / "Lift.hdf5"
    parts = tmp_path / "Lift.hdf5.parts"
    proc = subprocess.Popen(
        [
            sys.executable,
            "scripts/collect_demos.py",
            f"out_path={out}",
            "num_demos=40",
            "workers=2",
            "progress=false",
        ],
        cwd=ROOT,
        env={**os.environ, "VLA_ROOT": str(tmp_path)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: Ctrl-C reaches the workers too, as in a terminal
    )
    deadline = time.monotonic() + 240  # a guard against a hang: it waits on the collector, not on a clock
    while time.monotonic() < deadline and len(list(parts.glob("ep_*.hdf5"))) < 2:
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if "interrupted" in line]
    kept = len(list(parts.glob("ep_*.hdf5")))
    assert lines == [
        f"interrupted: {kept} Lift demo(s) are kept in {parts}; run the same command again to resume"
    ]
    assert kept >= 2 and not out.exists()
