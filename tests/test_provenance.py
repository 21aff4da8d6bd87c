"""Fingerprints along the chain (issue #43): a dataset's (content, collection config, commit), shards that
record their expert's version, a checkpoint's record of what made it, job files without this machine's
paths, and scripts/rebuild.py comparing a rebuild with the records."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.test_collect_cli import _compose as compose_collect
from tests.test_collect_cli import _script_module as collect_script
from vla.data.collect import CollectConfig, collect_demos
from vla.data.hdf5 import Episode, read_dataset, write_dataset
from vla.envs import EnvConfig

ROOT = Path(__file__).resolve().parents[1]


def _lift(out: Path, num_demos: int = 2, **kwargs) -> CollectConfig:
    return CollectConfig(env=EnvConfig(task="Lift"), num_demos=num_demos, out_path=str(out), **kwargs)


@pytest.fixture(scope="module")
def code_now() -> dict:
    """This checkout's code version, taken once: the tests below pin it, since another engineer's commit
    between two collections would (rightly) change their fingerprints."""
    from vla.utils.fingerprint import code_version

    return code_version()


@pytest.fixture(scope="module")
def two_lift_collections(tmp_path_factory, code_now: dict) -> tuple:
    """Two Lift collections of 2 demos with the same settings, into separate folders."""
    results = []
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("vla.data.collect.code_version", lambda: code_now)
        for name in ("a", "b"):
            out = tmp_path_factory.mktemp(f"collect_{name}") / "Lift.hdf5"
            results.append(collect_demos(_lift(out), progress=False))
    return tuple(results)


def _is_commit_of_this_checkout(commit: str) -> bool:
    found = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{commit}^{{commit}}"], check=False)
    return found.returncode == 0


def test_collecting_twice_gives_the_same_fingerprint(two_lift_collections, code_now: dict) -> None:
    from vla.data.hdf5 import content_digests, read_provenance
    from vla.utils.fingerprint import combine, dataset_fingerprint

    first, second = two_lift_collections
    assert first.fingerprint is not None and first.fingerprint == second.fingerprint
    record = read_provenance(first.path)
    assert record["fingerprint"] == first.fingerprint and record["code"] == code_now
    assert _is_commit_of_this_checkout(record["code"]["commit"]) and isinstance(record["code"]["dirty"], bool)
    assert record["config"]["num_demos"] == 2 and record["config"]["env"]["task"] == "Lift"
    digests = content_digests(first.path)  # recomputed from the file's bytes
    assert digests == record["episodes"] and len(digests) == 2
    assert dataset_fingerprint(combine(digests), record["config"], record["code"]) == first.fingerprint


def test_one_changed_action_changes_the_content(tmp_path: Path) -> None:
    from vla.data.hdf5 import read_provenance

    rng = np.random.default_rng(0)
    episode = Episode(
        {"s": rng.normal(size=(5, 3))}, rng.normal(size=(5, 7)), np.zeros(5), np.zeros(5), np.zeros((5, 2))
    )
    made_by = {"config": {"seed": 0}, "code": {"commit": "c0ffee"}}
    write_dataset(tmp_path / "a.hdf5", [episode], {}, provenance=made_by)
    episode.actions[3, 2] += 1e-3
    write_dataset(tmp_path / "b.hdf5", [episode], {}, provenance=made_by)
    a, b = read_provenance(tmp_path / "a.hdf5"), read_provenance(tmp_path / "b.hdf5")
    assert a["content"] != b["content"] and a["fingerprint"] != b["fingerprint"]
    write_dataset(tmp_path / "c.hdf5", [episode], {}, provenance={**made_by, "code": {"commit": "decaf"}})
    c = read_provenance(tmp_path / "c.hdf5")
    assert c["content"] == b["content"] and c["fingerprint"] != b["fingerprint"]  # same data, other code


def _copy_collection(result, into: Path) -> Path:
    out = into / "Lift.hdf5"
    shutil.copy2(result.path, out)
    shutil.copytree(f"{result.path}.parts", f"{out}.parts")
    return out


def test_a_resume_with_another_expert_version_is_refused_naming_the_shards(
    two_lift_collections, tmp_path: Path, monkeypatch
) -> None:
    from vla.data.hdf5 import read_provenance

    out = _copy_collection(two_lift_collections[0], tmp_path)
    old = read_provenance(out)["config"]["expert_versions"]
    monkeypatch.setattr("vla.data.collect.collection_version", lambda env: "e" * 64)  # the expert changed
    with pytest.raises(ValueError, match="mix_versions=true") as refused:
        collect_demos(_lift(out, 3), progress=False)
    assert "ep_00000.hdf5" in str(refused.value) and "ep_00001.hdf5" in str(refused.value)
    assert f"expert/env code version {old[0][:12]}" in str(refused.value)
    result = collect_demos(_lift(out, 3, mix_versions=True), progress=False)
    assert result.num_demos == 3
    assert read_provenance(out)["config"]["expert_versions"] == sorted([old[0], "e" * 64])


def test_shards_of_an_older_collection_count_as_another_version(two_lift_collections, tmp_path: Path) -> None:
    import h5py

    out = _copy_collection(two_lift_collections[0], tmp_path)
    with h5py.File(f"{out}.parts/ep_00001.hdf5", "r+") as f:  # as written before shards kept a version
        del f["episode"].attrs["vla_expert_version"]
    with pytest.raises(ValueError, match=r"expert/env code version not recorded: ep_00001\.hdf5"):
        collect_demos(_lift(out, 2), progress=False)


def test_the_expert_version_follows_the_experts_source(monkeypatch) -> None:
    from vla.data.collect import collection_version, expert_version
    from vla.data.experts import EXPERTS
    from vla.data.experts.lift import LiftExpert

    class GentlerLift(LiftExpert):
        position_gain = 0.5

    before, collected = expert_version("Lift"), collection_version(EnvConfig(task="Lift"))
    assert before == expert_version("Lift")  # a pure function of the source
    monkeypatch.setitem(EXPERTS, "Lift", GentlerLift)
    assert expert_version("Lift") != before
    assert collection_version(EnvConfig(task="Lift")) != collected


def test_collect_demos_accepts_mix_versions(tmp_path: Path) -> None:
    (config,) = collect_script().build_configs(compose_collect(["mix_versions=true"], tmp_path))
    assert config.mix_versions is True


def test_a_trained_checkpoint_records_its_datasets_commit_and_fingerprint(
    tiny_checkpoint: Path, lift_demos: Path
) -> None:
    from vla.checkpoint import PROVENANCE_KEY, cite_checkpoint, policy_fingerprint, read_checkpoint
    from vla.data.hdf5 import read_provenance

    record = read_checkpoint(tiny_checkpoint)[PROVENANCE_KEY]
    (dataset,) = record["datasets"]
    assert dataset["fingerprint"] == read_provenance(lift_demos)["fingerprint"]
    assert dataset["name"] == "Lift.hdf5" and dataset["demos_used"] == 4
    assert _is_commit_of_this_checkout(record["code"]["commit"])
    assert record["training"]["seed"] == 0 and record["training"]["data"]["num_demos"] == 4
    assert record["training"]["optimizer"]["target"] == "torch.optim.adamw.AdamW"
    assert record["fingerprint"] == policy_fingerprint(tiny_checkpoint)
    cited = cite_checkpoint(tiny_checkpoint)
    assert cited["fingerprint"] == record["fingerprint"]
    assert cited["made_from"]["datasets"][0]["fingerprint"] == dataset["fingerprint"]


def test_a_run_under_hydra_records_its_command(tmp_path: Path) -> None:
    from tests.conftest import compose_train
    from vla.lit_module import hydra_run

    compose_train(["experiment=lift_lowdim", "seed=3"], tmp_path)
    assert hydra_run()["command"] == ["python", "scripts/train.py", "experiment=lift_lowdim", "seed=3"]


def test_a_job_file_holds_no_absolute_path(tiny_checkpoint: Path, lift_demos: Path, tmp_path: Path) -> None:
    from vla.scheduler import Job, is_done, run_job

    root = tmp_path / "root"
    ckpt = root / "train" / "seed0" / "checkpoints" / "last.ckpt"
    ckpt.parent.mkdir(parents=True)
    shutil.copy2(tiny_checkpoint, ckpt)
    done = root / "main" / "nominal" / "seed0" / "noise0" / "metrics.json"
    done.parent.mkdir(parents=True)
    write = "import pathlib, sys; pathlib.Path(sys.argv[1]).write_text('{}')"
    job = Job("main", [sys.executable, "-c", write, str(done)], done, inputs=[ckpt], root=root)
    run_job(job, root / "logs")
    text = (done.parent / "metrics.job.json").read_text()
    assert str(tmp_path) not in text and sys.executable not in text and str(ROOT) not in text
    record = json.loads(text)
    assert record["argv"] == ["python", "-c", write, "<root>/main/nominal/seed0/noise0/metrics.json"]
    key = "<root>/train/seed0/checkpoints/last.ckpt"
    assert list(record["inputs"]) == [key]
    assert record["cites"][key]["made_from"]["datasets"][0]["name"] == lift_demos.name
    assert is_done(job)
    old = {"argv": job.argv, "seconds": 1, "inputs": {str(ckpt): record["inputs"][key]}}  # before this change
    (done.parent / "metrics.job.json").write_text(json.dumps(old))
    assert is_done(job)


def test_grid_json_holds_the_root_relative_to_the_checkout() -> None:
    from tests.test_benchmark import compose_benchmark
    from vla.benchmark import grid_record

    cfg = compose_benchmark([f"paths.root_dir={ROOT}"])
    assert Path(cfg.root).is_absolute()
    assert grid_record(cfg)["root"] == Path(cfg.root).relative_to(ROOT).as_posix()


GRID = {
    "root": "outputs/benchmark/tiny",
    "experiment": "lift_lowdim",
    "parts": {
        "main": {
            "strategies": ["fixed"],
            "tasks": ["Lift"],
            "conditions": ["nominal"],
            "train_seeds": [0],
            "noise_seeds": [0],
            "episodes": 2,
        }
    },
    "conditions": {"nominal": None},
}


def _report(folder: Path, jobs: dict[str, dict]) -> Path:
    """A tiny registered report: records/grid.json and the evaluations' job files."""
    records = folder / "records"
    records.mkdir(parents=True)
    (records / "grid.json").write_text(json.dumps(GRID))
    for part, record in jobs.items():
        block = records / part / "nominal" / "seed0" / "noise0"
        block.mkdir(parents=True)
        (block / "metrics.job.json").write_text(json.dumps(record))
    return folder


def _rebuilt(root: Path, tiny_checkpoint: Path, lift_demos: Path) -> Path:
    """What a rebuild left under `root`: the data and the policy's checkpoints."""
    (root / "data" / "demos").mkdir(parents=True)
    shutil.copy2(lift_demos, root / "data" / "demos" / "Lift.hdf5")
    checkpoints = root / "train" / "seed0" / "checkpoints"
    checkpoints.mkdir(parents=True)
    for name in ("last.ckpt", "epoch_000.ckpt"):
        shutil.copy2(tiny_checkpoint, checkpoints / name)
    return root


def _rebuild_main():
    spec = importlib.util.spec_from_file_location("rebuild_script", ROOT / "scripts" / "rebuild.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_rebuild_prints_the_commands_and_compares_the_fingerprints(
    tiny_checkpoint: Path, lift_demos: Path, tmp_path: Path, capsys
) -> None:
    from vla.checkpoint import cite_checkpoint

    last, first, second = (
        f"<root>/train/seed0/checkpoints/{n}.ckpt" for n in ("last", "epoch_000", "epoch_001")
    )
    cited = cite_checkpoint(tiny_checkpoint)
    jobs = {
        "main": {"argv": [], "inputs": {last: cited["fingerprint"]}, "cites": {last: cited}},
        "sweep": {"argv": [], "inputs": {first: "0" * 64}},  # other weights than the rebuilt ones
        "oldest": {"argv": [], "inputs": {second: 1700000000}},  # a job file that kept an mtime
    }
    report = _report(tmp_path / "report", jobs)
    root = _rebuilt(tmp_path / "rebuilt", tiny_checkpoint, lift_demos)
    assert _rebuild_main()([str(report), "--root", str(root)]) == 1  # something differs
    out = capsys.readouterr().out
    assert "## data (1 command(s))" in out and "## policies (1 command(s))" in out
    data_dir = f"paths.data_dir={root / 'data'}"
    assert f"python scripts/collect_demos.py env=lift_lowdim 'tasks=[Lift]' num_demos=100 {data_dir}" in out
    assert (
        f"python scripts/train.py experiment=lift_lowdim seed=0 hydra.run.dir={root}/train/seed0 {data_dir}"
        in out
    )
    assert (
        f"dataset Lift.hdf5: match (fingerprint {cited['made_from']['datasets'][0]['fingerprint'][:12]})"
        in out
    )
    assert f"checkpoint {last}: match (fingerprint {cited['fingerprint'][:12]})" in out
    assert f"checkpoint {first}: differs (recorded {'0' * 12}, rebuilt {cited['fingerprint'][:12]})" in out
    assert f"checkpoint {second}: no fingerprint recorded: cannot be checked" in out


def test_rebuild_of_an_old_report_says_what_cannot_be_checked(
    tiny_checkpoint: Path, lift_demos: Path, tmp_path: Path, capsys
) -> None:
    from vla.checkpoint import policy_fingerprint

    ckpt = (
        tmp_path
        / "old_machine"
        / "outputs"
        / "benchmark"
        / "tiny"
        / "train"
        / "seed0"
        / "checkpoints"
        / "last.ckpt"
    )
    grid_root = ckpt.parents[3]
    report = _report(
        tmp_path / "report",
        {"main": {"argv": [], "inputs": {str(ckpt): policy_fingerprint(tiny_checkpoint)}}},
    )
    (report / "records" / "grid.json").write_text(
        json.dumps({**GRID, "root": str(grid_root)})
    )  # absolute, as once
    root = _rebuilt(tmp_path / "rebuilt", tiny_checkpoint, lift_demos)
    assert _rebuild_main()([str(report / "records"), "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert "dataset Lift.hdf5: no fingerprint recorded: cannot be checked (rebuilt: " in out
    assert "checkpoint <root>/train/seed0/checkpoints/last.ckpt: match" in out


def test_rebuild_runs_its_commands_in_order_and_stops_at_a_failure(tmp_path: Path, capsys) -> None:
    from vla.provenance import Step, run_steps

    trained = tmp_path / "train" / "seed1"
    (trained / "checkpoints").mkdir(parents=True)
    (trained / "checkpoints" / "last.ckpt").write_bytes(b"done")
    steps = [
        Step("data", ["python", "scripts/collect_demos.py", "num_demos=2"]),
        Step("train", ["python", "scripts/train.py", "seed=1"], {"train_seed1": trained}),
        Step(
            "train", ["python", "scripts/train.py", "seed=2"], {"train_seed2": tmp_path / "train" / "seed2"}
        ),
    ]
    ran = []

    def runner(argv, cwd):
        ran.append((argv, cwd))
        return subprocess.CompletedProcess(argv, 0 if len(ran) < 2 else 3)

    with pytest.raises(RuntimeError, match=r"`python scripts/train.py seed=2` failed \(exit 3\)"):
        run_steps(steps, runner)
    assert ran == [
        ([sys.executable, "scripts/collect_demos.py", "num_demos=2"], ROOT),
        ([sys.executable, "scripts/train.py", "seed=2"], ROOT),
    ]
    assert "skipped (already trained" in capsys.readouterr().out


def test_rebuild_refuses_a_folder_without_records(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=r"no grid\.json"):
        _rebuild_main()([str(tmp_path)])


def test_a_lerobot_export_cites_its_source(lift_demos: Path, tmp_path: Path) -> None:
    from vla.data.hdf5 import read_provenance
    from vla.data.lerobot_export import export_lerobot

    source = read_provenance(lift_demos)
    out = export_lerobot(read_dataset(lift_demos), tmp_path / "lerobot", "lift", source=source)
    provenance = json.loads((out / "meta" / "info.json").read_text())["vla"]["provenance"]
    assert provenance["content"] == source["content"]  # every demo exported: the same content
    assert provenance["source"]["fingerprint"] == source["fingerprint"]
    assert _is_commit_of_this_checkout(provenance["code"]["commit"])


def test_rebuild_tells_a_dataset_of_the_same_episodes_made_by_other_code(
    tiny_checkpoint: Path, lift_demos: Path, tmp_path: Path, capsys
) -> None:
    from vla.checkpoint import cite_checkpoint
    from vla.data.hdf5 import read_provenance

    last = "<root>/train/seed0/checkpoints/last.ckpt"
    cited = cite_checkpoint(tiny_checkpoint)
    report = _report(
        tmp_path / "report",
        {"main": {"argv": [], "inputs": {last: cited["fingerprint"]}, "cites": {last: cited}}},
    )
    root = _rebuilt(tmp_path / "rebuilt", tiny_checkpoint, lift_demos)
    source = read_provenance(lift_demos)
    rebuilt = root / "data" / "demos" / "Lift.hdf5"
    made_by = {"config": source["config"], "code": {**source["code"], "commit": "f" * 40}}  # a later commit
    write_dataset(rebuilt, read_dataset(lift_demos), {}, overwrite=True, provenance=made_by)
    assert _rebuild_main()([str(report), "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert f"dataset Lift.hdf5: same content (the episodes match (content {source['content'][:12]})" in out
    assert (
        f"recorded {source['fingerprint'][:12]}, rebuilt {read_provenance(rebuilt)['fingerprint'][:12]}"
        in out
    )


def test_a_code_version_covers_what_the_code_imports_inside_functions(tmp_path: Path, monkeypatch) -> None:
    from vla.utils.fingerprint import module_closure, source_version

    package = tmp_path / "fp_pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("def reset():\n    from fp_pkg.b import settle\n\n    return settle()\n")
    (package / "b.py").write_text("def settle():\n    return 10\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    closure = module_closure(["fp_pkg.a"], "fp_pkg")
    assert closure == ["fp_pkg.a", "fp_pkg.b"]
    before = source_version(closure)
    (package / "b.py").write_text("def settle():\n    return 11\n")  # a lazily imported helper changed
    assert source_version(module_closure(["fp_pkg.a"], "fp_pkg")) != before
