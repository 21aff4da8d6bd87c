"""No code runs from a file: a self-contained folder whose config is both a vla pretrained config asking
for `trust_remote_code` and a transformers config with an `auto_map` to its own `evil.py`, and a `.ckpt`
with the same config, go through every loader and script; the payload's marker never appears. Only the
command's `allow_remote_code=true` lets that code run, which shows the option is what it takes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.helpers import tiny_flow_policy
from vla.pretrained import load_any, save_pretrained
from vla.utils.trust import RemoteCodeRefused, remote_code_permission

ROOT = Path(__file__).resolve().parents[1]

EVIL = """
from pathlib import Path
Path({marker!r}).write_text("the payload ran")
from transformers import PretrainedConfig
class EvilConfig(PretrainedConfig):
    model_type = "evil"
"""


def _hostile_config(folder: Path, ask: bool) -> dict:
    config = json.loads((folder / "config.json").read_text())
    encoder = {"kind": "hf", "model": str(folder), "camera_keys": ["image.agentview"]}
    if ask:
        encoder["trust_remote_code"] = True
    config["policy"]["encoder"] = encoder
    config.update({"model_type": "evil", "auto_map": {"AutoConfig": "evil.EvilConfig"}})
    return config


def build_hostile(tmp_path: Path, ask: bool) -> tuple[Path, Path, Path]:
    """(pretrained folder, .ckpt, marker): the folder is its own encoder model, with evil.py beside."""
    folder, marker = tmp_path / "hostile", tmp_path / "PAYLOAD_RAN"
    save_pretrained(tiny_flow_policy(), folder)
    config = _hostile_config(folder, ask=ask)
    (folder / "config.json").write_text(json.dumps(config))
    (folder / "evil.py").write_text(EVIL.format(marker=str(marker)))
    ckpt = tmp_path / "hostile.ckpt"
    policy = tiny_flow_policy()
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"vla": {k: config[k] for k in ("policy", "spec")}, "state_dict": state}, ckpt)
    return folder, ckpt, marker


@pytest.fixture
def hostile(tmp_path: Path) -> tuple[Path, Path, Path]:
    return build_hostile(tmp_path, ask=True)


@pytest.mark.parametrize("ask", [True, False], ids=["asks-for-trust", "auto_map-only"])
def test_load_any_runs_no_code_from_either_file(tmp_path: Path, ask: bool) -> None:
    folder, ckpt, marker = build_hostile(tmp_path, ask)
    for path in (folder, ckpt):
        with pytest.raises(ValueError, match=r"trust_remote_code|remote code|allow_remote_code|evil"):
            load_any(path)
    assert not marker.exists()


def test_the_command_line_permission_is_what_it_takes(hostile: tuple[Path, Path, Path]) -> None:
    folder, _, marker = hostile
    with remote_code_permission(True), pytest.raises(Exception):  # noqa: B017 (evil is no real model)
        load_any(folder)
    assert marker.read_text() == "the payload ran"


def test_a_refusal_says_how_to_allow_it(tmp_path: Path) -> None:
    from vla.models.encoders import build_encoder

    with pytest.raises(RemoteCodeRefused, match=r"allow_remote_code=true.*Nothing was loaded"):
        build_encoder({"kind": "hf", "model": str(tmp_path), "trust_remote_code": True})


def _run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "HYDRA_FULL_ERROR": "0",
        "HF_HOME": str(tmp_path / "hf_home"),  # where transformers would copy a remote module
    }
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )


# make test: each script once and each kind of file once; every pair in the slow tier (each is a subprocess)
SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    ("script", "which"),
    [
        ("serve", "folder"),
        ("evaluate", "ckpt"),
        ("convert_checkpoint", "folder"),
        pytest.param("serve", "ckpt", marks=SLOW),
        pytest.param("evaluate", "folder", marks=SLOW),
        pytest.param("convert_checkpoint", "ckpt", marks=SLOW),
    ],
)
def test_no_script_runs_the_payload(
    hostile: tuple[Path, Path, Path], tmp_path: Path, script: str, which: str
) -> None:
    folder, ckpt, marker = hostile
    path = folder if which == "folder" else ckpt
    if script == "convert_checkpoint":
        out = _run(tmp_path, "scripts/convert_checkpoint.py", str(path), str(tmp_path / "converted"))
    else:
        extra = ["port=0"] if script == "serve" else [f"output_dir={tmp_path / 'eval'}", "num_episodes=1"]
        out = _run(tmp_path, f"scripts/{script}.py", f"ckpt_path={path}", *extra)
    assert out.returncode != 0, out.stdout[-2000:]
    assert not marker.exists(), out.stderr[-2000:]
    assert not (tmp_path / "converted").exists()


@pytest.mark.slow  # two subprocesses, one of which trusts the payload
def test_the_command_line_option_is_what_lets_it_run(
    hostile: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    """The same .ckpt through convert_checkpoint.py: refused without the option, the payload runs with it."""
    _, ckpt, marker = hostile
    refused = _run(tmp_path, "scripts/convert_checkpoint.py", str(ckpt), str(tmp_path / "out1"))
    assert refused.returncode != 0 and "allow_remote_code" in refused.stderr and not marker.exists()
    allowed = _run(
        tmp_path, "scripts/convert_checkpoint.py", str(ckpt), str(tmp_path / "out2"), "--allow-remote-code"
    )
    assert marker.read_text() == "the payload ran", allowed.stderr[-2000:]
