"""Issue #37: output folders are claimed before anything is written into them, an overwrite replaces only
what the writer itself wrote, killed writers' temporaries are cleaned, the env count is capped, and a
partial evaluation is tied to its run (a forged or foreign one is refused, never resumed)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from tests.conftest import CONFIG_DIR
from tests.helpers import tiny_flow_policy
from vla.envs import EnvConfig
from vla.eval import evaluation
from vla.eval.evaluation import StrategyEvaluator
from vla.eval.rollout_config import RolloutConfig
from vla.inference.strategies import FixedChunk
from vla.pretrained import save_pretrained
from vla.types import EpisodeResult, ReplanRecord
from vla.utils.io import OUTPUT_MARKER, OutputExistsError, atomic_dir

ROOT = Path(__file__).resolve().parents[1]


def snapshot(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def dead_pid() -> int:
    """The pid of a child that has exited and been reaped: no live process has it (barring reuse)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


class FakeRunner:
    """Stands in for RolloutRunner: records how many envs each runner was asked for, builds none, and
    plays every other episode as a success (so a 100% table can only come from a forgery)."""

    built: ClassVar[list[int]] = []
    episodes_run: ClassVar[list[int]] = []

    def __init__(self, cfg: EnvConfig, num_envs: int, **_: object) -> None:
        self.task = cfg.task
        FakeRunner.built.append(num_envs)

    def run(self, policy, strategy, seeds, **_: object) -> tuple[list[EpisodeResult], list[ReplanRecord]]:
        FakeRunner.episodes_run.append(len(seeds))
        results = [
            EpisodeResult(self.task, strategy.name, i, s, i % 2 == 0, 5, 1, 1) for i, s in enumerate(seeds)
        ]
        records = [ReplanRecord(0, i, 0, 0, 4, 1, 1.0) for i in range(len(seeds))]
        return results, records

    def close(self) -> None:
        pass


@pytest.fixture
def fake_runner(monkeypatch: pytest.MonkeyPatch) -> type[FakeRunner]:
    FakeRunner.built, FakeRunner.episodes_run = [], []
    monkeypatch.setattr(evaluation, "RolloutRunner", FakeRunner)
    return FakeRunner


def evaluator(num_episodes: int = 2, num_envs: int = 1) -> StrategyEvaluator:
    strategies = {"a": FixedChunk(h=4), "b": FixedChunk(h=2)}
    return StrategyEvaluator(
        [EnvConfig(task="Lift")], strategies, RolloutConfig(num_episodes, num_envs=num_envs)
    )


# --- row 10: never more envs than episodes, never more than a stated maximum ------------------------------
def test_no_more_envs_are_built_than_there_are_episodes(fake_runner: type[FakeRunner]) -> None:
    evaluator(num_episodes=3, num_envs=8).run(None, progress=False)
    assert fake_runner.built == [3]


def test_a_million_envs_is_refused_before_any_is_built(fake_runner: type[FakeRunner]) -> None:
    with pytest.raises(ValueError, match=r"num_envs=1000000 .*at most 64"):
        evaluator(num_episodes=1, num_envs=1_000_000)
    assert fake_runner.built == []


def test_evaluate_refuses_a_million_envs_before_loading_the_policy(tmp_path: Path) -> None:
    ckpt = tmp_path / "never_read.ckpt"
    ckpt.write_bytes(b"not a checkpoint: the size check comes first")
    cfg = compose_eval(ckpt, tmp_path / "out", "num_envs=1000000", "num_episodes=1")
    with pytest.raises(ValueError, match=r"num_envs=1000000 .*at most 64"):
        from vla.evaluate import evaluate

        evaluate(cfg)


# --- rows 11 and 20: evaluate.py's folder is claimed; its files stay inside; partials are tied to the run
def compose_eval(ckpt: Path, out: Path, *extra: str):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose(
            "evaluate",
            overrides=[f"ckpt_path={ckpt}", "num_episodes=2", "strategy=[fixed,fixed_short]", *extra],
        )
    with open_dict(cfg):
        cfg.output_dir = str(out)
        cfg.paths.root_dir = str(out.parent)
    return cfg


@pytest.fixture
def pretrained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny policy as a pretrained directory: loads in well under a second, no training."""
    return save_pretrained(tiny_flow_policy(), tmp_path_factory.mktemp("policy") / "pretrained")


def run_evaluate(ckpt: Path, out: Path, *extra: str) -> dict:
    from vla.evaluate import evaluate

    return evaluate(compose_eval(ckpt, out, "progress=false", *extra))


def test_evaluate_refuses_a_users_folder_and_leaves_it_byte_for_byte(
    tmp_path: Path, pretrained: Path, fake_runner: type[FakeRunner]
) -> None:
    theirs = tmp_path / "theirs"
    (theirs / "Lift").mkdir(parents=True)
    (theirs / "metrics.json").write_text('{"their": "numbers"}')
    (theirs / "Lift" / "episodes.csv").write_text("their,episodes\n")
    (theirs / "notes.txt").write_text("my notes")
    before = snapshot(theirs)
    with pytest.raises(OutputExistsError, match=r"theirs.*notes\.txt"):
        run_evaluate(pretrained, theirs)
    assert snapshot(theirs) == before and fake_runner.episodes_run == []


def test_evaluate_marks_its_folder_resumes_there_and_replaces_results_only_with_overwrite(
    tmp_path: Path, pretrained: Path, fake_runner: type[FakeRunner]
) -> None:
    out = tmp_path / "eval"
    first = run_evaluate(pretrained, out)
    assert json.loads((out / OUTPUT_MARKER).read_text())["kind"] == "evaluation"
    assert run_evaluate(pretrained, out) == first  # the same run: resumed from its partials
    assert fake_runner.episodes_run == [2, 2]  # both blocks ran once, the rerun ran nothing
    before = snapshot(out)
    with pytest.raises(OutputExistsError, match=r"metrics\.json.*overwrite=true"):
        run_evaluate(pretrained, out, "seed=5")  # another run's results would replace these
    assert snapshot(out) == before
    run_evaluate(pretrained, out, "seed=5", "overwrite=true")


@pytest.mark.parametrize("where", ["../victim.txt", "/ABS/victim.txt", "link/victim.txt"])
def test_every_file_stays_inside_the_output_folder(
    tmp_path: Path, pretrained: Path, fake_runner: type[FakeRunner], where: str
) -> None:
    out, outside = tmp_path / "eval", tmp_path / "outside"
    outside.mkdir()
    if where.startswith("link"):
        out.mkdir()
        (out / "link").symlink_to(outside, target_is_directory=True)
    where = where.replace("/ABS", str(outside))
    with pytest.raises(ValueError, match=r"metrics_file=.*victim\.txt.*inside"):
        run_evaluate(pretrained, out, f"metrics_file={where}")
    assert not (tmp_path / "victim.txt").exists() and not list(outside.iterdir())
    assert fake_runner.episodes_run == []


def test_a_forged_partial_evaluation_is_refused_not_resumed(
    tmp_path: Path, pretrained: Path, fake_runner: type[FakeRunner]
) -> None:
    out = tmp_path / "eval"
    run_evaluate(pretrained, out)
    (part,) = (out / "partial").glob("*/Lift__fixed.json")
    payload = json.loads(part.read_text())
    for row in payload["results"]:
        row["success"] = True  # every episode a success
    part.write_text(json.dumps(payload))
    with pytest.raises(ValueError, match=r"Lift__fixed\.json.*(edited|digest)"):
        run_evaluate(pretrained, out)
    assert fake_runner.episodes_run == [2, 2]  # nothing was resumed, nothing rerun


def test_a_partial_of_another_run_is_refused(
    tmp_path: Path, pretrained: Path, fake_runner: type[FakeRunner]
) -> None:
    from vla.evaluate import evaluation_key

    out = tmp_path / "eval"
    run_evaluate(pretrained, out)
    (theirs,) = (out / "partial").iterdir()
    other = compose_eval(pretrained, out, "progress=false", "seed=7")
    shutil.copytree(theirs, out / "partial" / evaluation_key(other))  # its seeds are not this run's
    with pytest.raises(ValueError, match=r"Lift__fixed\.json.*another run"):
        run_evaluate(pretrained, out, "seed=7")
    assert fake_runner.episodes_run == [2, 2]


def test_an_evaluator_partial_is_checked_without_evaluate_too(
    tmp_path: Path, fake_runner: type[FakeRunner]
) -> None:
    evaluator().run(None, resume_dir=tmp_path, progress=False)
    part = tmp_path / "Lift__a.json"
    payload = json.loads(part.read_text())
    payload["results"][1]["success"] = True
    part.write_text(json.dumps(payload))
    with pytest.raises(ValueError, match=r"Lift__a\.json.*(edited|digest)"):
        evaluator().run(None, resume_dir=tmp_path, progress=False)


# --- row 12: an overwrite removes only names the writer's marker lists and the writer produces ----------
def user_files(path: Path) -> None:
    (path / "sub").mkdir(parents=True)
    (path / "notes.txt").write_text("my notes")
    (path / "sub" / "data.bin").write_bytes(os.urandom(64))


@pytest.mark.parametrize(
    "forgery",
    [
        {"kind": "pretrained", "written_by": "vla"},
        {"kind": "pretrained", "written_by": "vla", "owns": ["notes.txt", "sub/data.bin", "config.json"]},
        None,  # no marker: a legacy-looking config.json (the format save_pretrained writes)
    ],
)
def test_overwrite_never_deletes_files_the_writer_did_not_write(tmp_path: Path, forgery: dict | None) -> None:
    target = tmp_path / "mine"
    user_files(target)
    if forgery is None:
        (target / "config.json").write_text(json.dumps({"format": "vla.pretrained/1"}))
    else:
        (target / OUTPUT_MARKER).write_text(json.dumps(forgery))
    before = snapshot(target)
    with pytest.raises(OutputExistsError, match=r"mine.*notes\.txt"):
        save_pretrained(tiny_flow_policy(), target, overwrite=True)
    assert snapshot(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


def test_convert_overwrite_keeps_its_input_checkpoint_inside_the_old_output(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import convert_checkpoint

    out = tmp_path / "policy"
    policy = tiny_flow_policy()
    save_pretrained(policy, out)
    ckpt = out / "last.ckpt"
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"vla": policy.export_config(), "state_dict": state}, ckpt)
    before = snapshot(out)
    monkeypatch.setattr(sys, "argv", ["convert_checkpoint.py", str(ckpt), str(out), "--overwrite"])
    with pytest.raises(SystemExit, match=r"last\.ckpt"):
        convert_checkpoint.main()
    assert snapshot(out) == before


def test_overwrite_replaces_a_genuine_previous_output_and_lists_what_it_owns(tmp_path: Path) -> None:
    target = tmp_path / "out"
    with atomic_dir(target, "thing") as tmp:
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a").write_text("old")
        (tmp / "b").write_text("old")
    assert json.loads((target / OUTPUT_MARKER).read_text())["owns"] == ["b", "sub/a"]
    with atomic_dir(target, "thing", overwrite=True) as tmp:
        (tmp / "b").write_text("new")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a").write_text("new")
    assert (target / "b").read_text() == "new" and (target / "sub" / "a").read_text() == "new"
    (target / "mine.txt").write_text("a file put there since")
    with pytest.raises(OutputExistsError, match=r"mine\.txt"), atomic_dir(target, "thing", True) as tmp:
        (tmp / "b").write_text("newer")
    assert (target / "mine.txt").read_text() == "a file put there since"


# --- row 22: a killed writer's temporaries are cleaned by the next run -----------------------------------
def test_a_dead_writers_temporaries_are_cleaned_and_nothing_else(tmp_path: Path) -> None:
    target, pid = tmp_path / "out", dead_pid()
    ours = [tmp_path / f".out.tmp-{pid}", tmp_path / f".out.old-{pid}"]
    for leftover in ours:
        leftover.mkdir()
        (leftover / OUTPUT_MARKER).write_text(json.dumps({"kind": "thing", "written_by": "vla"}))
        (leftover / "half").write_text("half written")
    alive = tmp_path / f".out.tmp-{os.getppid()}"  # a live writer's: not ours to remove
    unmarked = tmp_path / f".out.tmp-{pid + 1}"  # no marker: someone's folder with an odd name
    other_kind = tmp_path / f".out.old-{pid + 2}"
    for keep in (alive, unmarked, other_kind):
        keep.mkdir()
    for keep, kind in ((alive, "thing"), (other_kind, "pretrained")):
        (keep / OUTPUT_MARKER).write_text(json.dumps({"kind": kind, "written_by": "vla"}))
    with atomic_dir(target, "thing") as tmp:
        (tmp / "a").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["out", alive.name, unmarked.name, other_kind.name]
    )


def test_a_records_copy_with_fewer_parts_replaces_the_previous_copy(tmp_path: Path) -> None:
    """The records copy's file set varies between runs (parts, seed sets): its writer says which paths it
    produces, so a rebuild from fewer parts replaces the old copy instead of refusing it."""
    from vla.eval.records import write_episodes_csv
    from vla.report.sources import copy_records

    root = tmp_path / "root"
    for part in ("main", "pilot"):
        rows = [EpisodeResult("Lift", "aac", 0, 7, True, 40, 3, 60, None)]
        write_episodes_csv(rows, root / part / "nominal" / "seed0" / "noise0" / "Lift" / "episodes.csv")
    copy_records(root, tmp_path / "report")
    shutil.rmtree(root / "pilot")
    copy_records(root, tmp_path / "report")
    assert sorted(p.name for p in (tmp_path / "report" / "records").iterdir()) == [OUTPUT_MARKER, "main"]


@pytest.mark.parametrize("what", ["their files", "a link"])
def test_task_artifacts_are_not_written_among_someones_files_or_through_a_link(
    tmp_path: Path, what: str
) -> None:
    from tests.eval.test_artifacts import DESCRIBE, H, records, results
    from vla.eval.stats import task_evaluation
    from vla.report.artifacts import write_evaluation_artifacts

    out, elsewhere = tmp_path / "Lift", tmp_path / "elsewhere"
    elsewhere.mkdir()
    if what == "a link":
        out.symlink_to(elsewhere, target_is_directory=True)
    else:
        out.mkdir()
        (out / "notes.txt").write_text("my notes")
        (out / "episodes.csv").write_text("their episodes")
    before = snapshot(tmp_path)
    with pytest.raises(OutputExistsError, match=r"Lift (is a link|holds .*notes\.txt)"):
        write_evaluation_artifacts(out, task_evaluation("Lift", results(), records(), "fixed"), H, DESCRIBE)
    assert snapshot(tmp_path) == before


def test_a_hydra_config_left_by_an_earlier_compose_is_not_a_run_directory(tmp_path: Path) -> None:
    """compose(return_hydra_config=True) leaves HydraConfig set with runtime.output_dir unset (`???`): a
    later claim in the same process (another test, a notebook) must not trip over it."""
    from hydra.core.hydra_config import HydraConfig

    from vla.evaluate import hydra_files

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        HydraConfig().set_config(compose("evaluate", return_hydra_config=True))
    assert HydraConfig.initialized()
    assert hydra_files(tmp_path) == set()


def test_a_converted_policy_names_its_checkpoint_by_name_and_digest_not_by_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(ROOT / "scripts"))
    import convert_checkpoint

    from vla.utils.io import sha256_of

    policy = tiny_flow_policy()
    ckpt = tmp_path / "private" / "me" / "last.ckpt"
    ckpt.parent.mkdir(parents=True)
    state = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    torch.save({"vla": policy.export_config(), "state_dict": state}, ckpt)
    out = tmp_path / "shared"
    monkeypatch.setattr(sys, "argv", ["convert_checkpoint.py", str(ckpt), str(out)])
    convert_checkpoint.main()
    config = (out / "config.json").read_text()
    assert json.loads(config)["converted_from"] == {"file": "last.ckpt", "sha256": sha256_of(ckpt)}
    assert str(tmp_path) not in config
