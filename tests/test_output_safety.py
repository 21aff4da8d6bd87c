"""Writers never destroy what they did not create, sizes are checked before memory is spent, and every
load error names the file and what it expected."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.helpers import RunIf, tiny_flow_policy
from vla.checkpoint import CheckpointError, load_policy
from vla.data.hdf5 import Episode, read_dataset, write_dataset
from vla.pretrained import PretrainedError, from_pretrained, save_pretrained
from vla.utils.io import OUTPUT_MARKER, OutputExistsError, atomic_dir

ROOT = Path(__file__).resolve().parents[1]


def user_folder(path: Path) -> dict[str, bytes]:
    """A folder of someone else's files; returns their bytes to compare with afterwards."""
    (path / "sub").mkdir(parents=True)
    (path / "notes.txt").write_text("my notes")
    (path / "sub" / "data.bin").write_bytes(os.urandom(64))
    return snapshot(path)


def snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def episode(seed: int = 0, length: int = 4) -> Episode:
    rng = np.random.default_rng(seed)
    obs = {"robot0_eef_pos": rng.normal(size=(length, 3)).astype(np.float32)}
    dones = np.r_[np.zeros(length - 1), 1]
    return Episode(
        obs, rng.uniform(-1, 1, (length, 7)), np.zeros(length), dones, rng.normal(size=(length, 5))
    )


# --- writers ------------------------------------------------------------------------------------


def _write_pretrained(target: Path, overwrite: bool = False) -> None:
    save_pretrained(tiny_flow_policy(), target, overwrite=overwrite)


def _write_lerobot(target: Path, overwrite: bool = False) -> None:
    from vla.data.lerobot_export import export_lerobot

    export_lerobot([episode(0), episode(1)], target, "lift", overwrite=overwrite)


def _write_report(target: Path, overwrite: bool = False) -> None:
    from vla.report.benchmark import write_report

    write_report(ROOT / "docs" / "pilot" / "records", target, overwrite=overwrite)


WRITERS = {"pretrained": _write_pretrained, "lerobot": _write_lerobot, "report": _write_report}


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_a_folder_of_other_files_survives_byte_for_byte(tmp_path: Path, kind: str) -> None:
    target = tmp_path / "mine"
    before = user_folder(target)
    with pytest.raises(OutputExistsError, match=r"mine.*notes\.txt"):
        WRITERS[kind](target)
    assert snapshot(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]  # no temporaries left behind


@pytest.mark.parametrize(
    "kind", [pytest.param(k, marks=pytest.mark.slow) if k == "report" else k for k in sorted(WRITERS)]
)  # the report writer runs a whole report (~12 s): slow tier
def test_a_previous_output_is_replaced_only_with_overwrite(tmp_path: Path, kind: str) -> None:
    target = tmp_path / "out"
    WRITERS[kind](target)
    assert (target / OUTPUT_MARKER).is_file()
    before = snapshot(target)
    with pytest.raises(OutputExistsError, match="overwrite"):
        WRITERS[kind](target)
    assert snapshot(target) == before
    WRITERS[kind](target, overwrite=True)
    assert (target / OUTPUT_MARKER).is_file()


@pytest.mark.parametrize("kind", ["pretrained", "lerobot"])
def test_a_plain_file_in_the_way_is_refused(tmp_path: Path, kind: str) -> None:
    target = tmp_path / "a_file"
    target.write_text("keep me")
    with pytest.raises(OutputExistsError, match=r"a_file exists and is a file"):
        WRITERS[kind](target, overwrite=True)
    assert target.read_text() == "keep me" and sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_a_writer_killed_midway_leaves_the_old_output_whole(tmp_path: Path) -> None:
    """A real kill (os._exit inside the second file's write), not an exception the writer could clean up."""
    target = tmp_path / "policy"
    _write_pretrained(target)
    before = snapshot(target)
    script = textwrap.dedent(
        f"""
        import os, safetensors.torch as st
        from tests.helpers import RunIf, tiny_flow_policy
        from vla.pretrained import save_pretrained
        calls = []
        real = st.save_file
        def dying(*a, **k):
            calls.append(1)
            if len(calls) == 2:
                os._exit(9)
            return real(*a, **k)
        st.save_file = dying
        save_pretrained(tiny_flow_policy(), {str(target)!r}, overwrite=True)
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, timeout=600)
    assert out.returncode == 9, out.stderr.decode()[-2000:]
    assert snapshot(target) == before
    from_pretrained(target)  # still loads
    (leftover,) = [p.name for p in tmp_path.iterdir() if p.name != "policy"]
    assert leftover.startswith(".policy.tmp-")
    _write_pretrained(target, overwrite=True)  # and the leftover temporary does not block the next write
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]  # which removes the dead writer's


def test_atomic_dir_failure_keeps_the_old_output(tmp_path: Path) -> None:
    target = tmp_path / "out"
    with atomic_dir(target, "thing") as tmp:
        (tmp / "a").write_text("old")
    with pytest.raises(RuntimeError), atomic_dir(target, "thing", overwrite=True) as tmp:
        (tmp / "a").write_text("new")
        raise RuntimeError("interrupted")
    assert (target / "a").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_dataset_files_replace_only_datasets_and_only_with_overwrite(tmp_path: Path) -> None:
    notes = tmp_path / "notes.hdf5"
    notes.write_text("not a dataset")
    with pytest.raises(
        OutputExistsError, match=r"notes\.hdf5 exists and is a file that is not an HDF5 dataset"
    ):
        write_dataset(notes, [episode()], {}, overwrite=True)
    assert notes.read_text() == "not a dataset"
    path = tmp_path / "d.hdf5"
    write_dataset(path, [episode()], {})
    with pytest.raises(OutputExistsError, match="overwrite"):
        write_dataset(path, [episode(1), episode(2)], {})
    assert len(read_dataset(path)) == 1
    write_dataset(path, [episode(1), episode(2)], {}, overwrite=True)
    assert len(read_dataset(path)) == 2


def test_collection_refuses_a_file_it_did_not_write(tmp_path: Path) -> None:
    from vla.data.collect import CollectConfig, collect_demos

    out = tmp_path / "Lift.hdf5"
    out.write_text("someone's file")
    with pytest.raises(OutputExistsError, match=r"Lift\.hdf5"):
        collect_demos(CollectConfig(num_demos=1, out_path=str(out)), progress=False)
    assert out.read_text() == "someone's file" and not Path(f"{out}.parts").exists()


def test_report_cli_names_the_folder_it_refuses(tmp_path: Path) -> None:
    before = user_folder(tmp_path / "docs")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "scripts/report.py", "docs/pilot/records", "--out", str(tmp_path / "docs")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode != 0 and "docs already exists and holds notes.txt" in out.stderr, out.stderr[-1500:]
    assert snapshot(tmp_path / "docs") == before


# --- sizes before memory ------------------------------------------------------------------------


@RunIf(linux_proc=True)  # peak RSS is read from /proc
@pytest.mark.parametrize(("edit", "key"), [("hidden", "head.net.0"), ("state", "head.net.0.weight")])
def test_a_config_that_asks_for_gigabytes_is_refused_before_allocating(
    tmp_path: Path, edit: str, key: str
) -> None:
    target = tmp_path / "policy"
    _write_pretrained(target)
    config = json.loads((target / "config.json").read_text())
    if edit == "hidden":
        config["policy"]["head"]["hidden_dim"] = (
            30_000  # inside MLPHeadConfig's bound (32768), and 3.6 GB of weights
        )
    else:
        config["spec"]["state_dims"]["a"] = 10**9
    (target / "config.json").write_text(json.dumps(config))
    script = textwrap.dedent(
        f"""
        import json, time
        from vla.pretrained import PretrainedError, load_any
        start = time.perf_counter()
        try:
            load_any({str(target)!r})
            message = None
        except PretrainedError as err:
            message = str(err)
        seconds = time.perf_counter() - start
        # peak RSS of this process's memory map (ru_maxrss would carry the forking parent's peak across exec)
        status = open("/proc/self/status").read().split("VmHWM:")[1]
        rss = int(status.split()[0]) * 1024
        print(json.dumps({{"message": message, "seconds": seconds, "rss": rss}}))
        """
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["message"] and key in result["message"] and "config implies" in result["message"]
    # refused from the config alone, before any tensor is allocated: the process never reaches 1 GiB
    # (its time is printed for a reader, never asserted: a loaded machine may take any time)
    assert result["rss"] < 1 << 30, result


# --- errors that say what is wrong --------------------------------------------------------------


def _pretrained_with_config(tmp_path: Path, content: bytes) -> Path:
    target = tmp_path / "policy"
    _write_pretrained(target)
    (target / "config.json").write_bytes(content)
    return target


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"[1, 2, 3]", r"config\.json: holds a JSON list, expected an object"),
        (b"\xff\xfe\x00binary", r"config\.json: not UTF-8 text"),
        (b'{"format": "vla.pretrained/1", "policy": [], "spec": {}}', r"config\.json: 'policy' is list"),
    ],
)
def test_a_bad_config_json_is_named(tmp_path: Path, content: bytes, match: str) -> None:
    with pytest.raises(PretrainedError, match=match):
        from_pretrained(_pretrained_with_config(tmp_path, content))


def test_a_weight_of_the_wrong_shape_is_named_with_both_sizes(tmp_path: Path) -> None:
    from safetensors.torch import load_file, save_file

    target = tmp_path / "policy"
    _write_pretrained(target)
    state = load_file(str(target / "model.safetensors"))
    state["head.net.0.bias"] = torch.zeros(5)
    save_file(state, str(target / "model.safetensors"))
    with pytest.raises(
        PretrainedError, match=r"'head\.net\.0\.bias' has shape \[5\] but the config implies \[32\]"
    ):
        from_pretrained(target)


def _checkpoint(tmp_path: Path, policy=None, payload: dict | None = None) -> Path:
    policy = policy or tiny_flow_policy()
    path = tmp_path / "bad.ckpt"
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"vla": payload if payload is not None else policy.export_config(), "state_dict": state}, path)
    return path


def test_a_checkpoint_with_bad_types_is_named(tmp_path: Path) -> None:
    payload = tiny_flow_policy().export_config()
    payload["policy"]["horizon"] = "eight"
    with pytest.raises(CheckpointError, match=r"bad\.ckpt.*not a valid policy config"):
        load_policy(_checkpoint(tmp_path, payload=payload))
    payload["spec"]["action_dim"] = -3
    with pytest.raises(CheckpointError, match=r"bad\.ckpt.*spec\.action_dim must be a whole number"):
        load_policy(_checkpoint(tmp_path, payload=payload))


def test_a_checkpoint_of_the_wrong_shape_is_named(tmp_path: Path) -> None:
    payload = tiny_flow_policy().export_config()
    payload["policy"]["head"]["hidden_dim"] = 64
    with pytest.raises(CheckpointError, match=r"bad\.ckpt.*has shape \[32.*config implies \[64"):
        load_policy(_checkpoint(tmp_path, payload=payload))


def test_random_bytes_are_not_called_objects(tmp_path: Path) -> None:
    path = tmp_path / "noise.ckpt"
    path.write_bytes(os.urandom(4096))
    with pytest.raises(CheckpointError, match=r"noise\.ckpt is not a readable torch checkpoint") as err:
        load_policy(path)
    assert "objects that are not data" not in str(err.value)


@pytest.mark.parametrize("where", ["pretrained", "ckpt"])
@pytest.mark.parametrize("defect", ["nan_weight", "zero_scale"])
def test_non_finite_weights_and_zero_scales_are_refused(tmp_path: Path, where: str, defect: str) -> None:
    policy = tiny_flow_policy()
    with torch.no_grad():
        if defect == "nan_weight":
            policy.head.net[0].weight[0, 0] = float("nan")
        else:
            policy.action_normalizer.scale[2] = 0.0
    match = (
        r"non-finite" if defect == "nan_weight" else r"action_normalizer\.scale has 1 entries outside \[1e-07"
    )
    if where == "pretrained":
        save_pretrained(policy, tmp_path / "p")
        with pytest.raises(PretrainedError, match=match):
            from_pretrained(tmp_path / "p")
    else:
        with pytest.raises(CheckpointError, match=match):
            load_policy(_checkpoint(tmp_path, policy))


def test_a_truncated_partial_evaluation_is_named(tmp_path: Path) -> None:
    from vla.eval.evaluation import PartOf, _load_part

    part = tmp_path / "partial_fixed.json"
    part.write_text('{"results": [{"task": "Lift", "strat')
    with pytest.raises(ValueError, match=r"partial_fixed\.json: a saved part .* not valid JSON.*delete"):
        _load_part(part, PartOf(None, "Lift", "fixed"), [0])
