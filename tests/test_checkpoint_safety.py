"""No file runs code: a crafted checkpoint is refused, with a clear error, by every entry point that loads
one, and its payload never runs. The payload is real: plain `torch.load(weights_only=False)` runs it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.conftest import compose_train
from vla.checkpoint import CheckpointError, load_policy, read_checkpoint
from vla.inference.strategies import BidirectionalDecoding
from vla.train import resolve_ckpt_path, train

ROOT = Path(__file__).resolve().parents[1]
REFUSED = r"refusing to load .*weights_only=True.*nothing in it was executed"


class Payload:
    """Unpickling this writes `marker`: what a hostile checkpoint would do, harmlessly."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('payload ran')",))


@pytest.fixture
def crafted(tiny_checkpoint: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A real vla checkpoint with one extra entry that runs code when unpickled; (path, marker)."""
    marker = tmp_path / "pwned.txt"
    ckpt = read_checkpoint(tiny_checkpoint)
    ckpt["vla"]["notes"] = Payload(marker)
    path = tmp_path / "run" / "checkpoints" / "last.ckpt"
    path.parent.mkdir(parents=True)
    torch.save(ckpt, path)
    return path, marker


def test_the_payload_is_real(crafted: tuple[Path, Path]) -> None:
    path, marker = crafted
    torch.load(path, weights_only=False)  # what vla used to do
    assert marker.read_text() == "payload ran"


def test_load_policy_and_the_weak_checkpoint_refuse_it(crafted: tuple[Path, Path]) -> None:
    path, marker = crafted
    with pytest.raises(CheckpointError, match=REFUSED):
        load_policy(path)
    with pytest.raises(CheckpointError, match=REFUSED):
        BidirectionalDecoding(weak_checkpoint=str(path)).start(1)
    assert not marker.exists()


def test_resume_refuses_it(crafted: tuple[Path, Path], lift_demos: Path, tmp_path: Path) -> None:
    path, marker = crafted
    cfg = compose_train(
        [f"data.dataset_path={lift_demos}", "data.num_demos=4", f"ckpt_path={path}", "logger=[csv]"], tmp_path
    )
    with pytest.raises(CheckpointError, match=REFUSED):
        resolve_ckpt_path(str(path), cfg)
    with pytest.raises(CheckpointError, match=REFUSED):
        train(cfg)
    assert not marker.exists()


def run_script(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HYDRA_FULL_ERROR": "0"}
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )


@pytest.mark.slow  # two scripts in subprocesses; the in-process loaders are checked in make test
def test_evaluate_and_bench_scripts_refuse_it(crafted: tuple[Path, Path], tmp_path: Path) -> None:
    path, marker = crafted
    out = run_script(
        "scripts/evaluate.py", f"ckpt_path={path}", f"output_dir={tmp_path / 'eval'}", "num_episodes=1"
    )
    assert out.returncode != 0 and "refusing to load" in out.stderr, out.stderr[-2000:]
    bench = run_script("scripts/bench_inference.py", "--ckpt", str(path), "--samples", "1", "--repeats", "1")
    assert bench.returncode != 0 and "refusing to load" in bench.stderr, bench.stderr[-2000:]
    assert not marker.exists()


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"just some text, renamed to .ckpt\n", r"not a readable torch checkpoint"),
        (b"", r"not a readable torch checkpoint"),
    ],
)
def test_files_that_are_not_checkpoints_are_named(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "notes.ckpt"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match=rf"notes\.ckpt.*{match}|{match}.*notes\.ckpt"):
        load_policy(path)


def test_a_torch_file_without_a_policy_is_named(tmp_path: Path) -> None:
    path = tmp_path / "weights.pt"
    torch.save({"weight": torch.zeros(2)}, path)
    with pytest.raises(CheckpointError, match=r"weights\.pt is not a vla checkpoint"):
        load_policy(path)


def test_the_policy_fingerprint_follows_the_weights_not_the_paths(tmp_path: Path) -> None:
    from vla.checkpoint import policy_fingerprint

    def save(name: str, weight: float, where: str) -> Path:
        path = tmp_path / name
        state = {"w": torch.full((2, 3), weight), "h": torch.ones(2, dtype=torch.bfloat16)}
        torch.save(
            {"vla": {"policy": {"horizon": 16}}, "state_dict": state, "callbacks": {"dirpath": where}}, path
        )
        return path

    here, elsewhere = save("a.ckpt", 0.5, "/clone/a"), save("b.ckpt", 0.5, "/clone/b")
    assert policy_fingerprint(here) == policy_fingerprint(elsewhere)  # a retraining in another clone
    assert policy_fingerprint(save("c.ckpt", 0.25, "/clone/a")) != policy_fingerprint(here)
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"not a checkpoint")
    assert len(policy_fingerprint(garbage)) == 64  # not a checkpoint: its bytes (the job then fails loudly)
