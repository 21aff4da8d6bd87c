"""scripts/collect_demos.py end to end: Hydra overrides in, a robomimic file and a summary out."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vla.data.hdf5 import read_dataset

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "collect_demos.py"


def _run(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "VLA_ROOT": str(tmp_path), "HYDRA_FULL_ERROR": "0"}
    return subprocess.run(
        [sys.executable, str(SCRIPT), *overrides],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_collects_demos_into_the_data_dir(tmp_path: Path) -> None:
    proc = _run(tmp_path, "num_demos=2", "workers=1", "progress=false")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "data" / "demos" / "Lift.hdf5"
    assert out.exists()
    assert len(read_dataset(out)) == 2
    assert str(out) in proc.stdout and "2 demos" in proc.stdout
    assert list((tmp_path / "outputs" / "collect").rglob("collect_summary.json"))


def test_misspelled_override_fails_clearly(tmp_path: Path) -> None:
    proc = _run(tmp_path, "num_demo=2")
    assert proc.returncode != 0
    assert "num_demo" in proc.stderr and "not in struct" in proc.stderr
    assert not (tmp_path / "data").exists()


def _compose(overrides: list[str], root: Path):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "configs"), version_base="1.3"):
        cfg = compose("collect", overrides=overrides, return_hydra_config=True)
        HydraConfig().set_config(cfg)
        with open_dict(cfg):
            cfg.paths.root_dir = str(root)
            del cfg["hydra"]
    return cfg


def _script_module():
    spec = importlib.util.spec_from_file_location("collect_demos_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_several_tasks_get_one_file_each(tmp_path: Path) -> None:
    script = _script_module()
    configs = script.build_configs(_compose(["tasks=[Lift,Stack]", "noise.action_std=0.0"], tmp_path))
    assert [c.env.task for c in configs] == ["Lift", "Stack"]
    assert [c.out_path for c in configs] == [
        str(tmp_path / "data/demos/Lift.hdf5"),
        str(tmp_path / "data/demos/Stack.hdf5"),
    ]
    assert all(c.noise.action_std == 0.0 for c in configs)
    with pytest.raises(ValueError, match="out_path"):
        script.build_configs(_compose(["tasks=[Lift,Stack]", f"out_path={tmp_path}/one.hdf5"], tmp_path))
    with pytest.raises(ValueError, match="unknown task"):
        script.build_configs(_compose(["tasks=[Lfit]"], tmp_path))
    with pytest.raises(ValueError, match=r"unknown key.*typo"):
        script.build_configs(_compose(["+typo=1"], tmp_path))
