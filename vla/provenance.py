"""Rebuilding a registered result (scripts/rebuild.py): from a report's records (grid.json and the
evaluations' job files), the commands that rebuild its data and its policies into a fresh root, and a
comparison of what they made with the fingerprints the records hold (a dataset's: content, collection
config and commit; a checkpoint's: its weights and policy config). A record that holds none says so."""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vla.benchmark import _hydra_value, _training_jobs
from vla.eval.benchmark_records import job_files
from vla.grid import BenchmarkConfig, from_record
from vla.utils.fingerprint import NO_FINGERPRINT, REPO, portable_argv, portable_path, resolve_portable

COLLECT_SCRIPT, TRAIN_SCRIPT = "scripts/collect_demos.py", "scripts/train.py"


@dataclass
class Step:
    """One command of a rebuild; `outputs` are the files it makes, `note` what the plan could not settle."""

    kind: str  # data | train
    argv: list[str]
    outputs: dict[str, Path] = field(default_factory=dict)  # name (dataset file, run dir) -> path
    note: str = ""

    def command(self) -> str:
        return shlex.join(self.argv)


@dataclass
class Expected:
    kind: str  # dataset | checkpoint
    name: str  # as the records name it
    path: Path | None  # where the rebuild puts it (None: not under the grid's root)
    fingerprints: set[str]  # recorded; empty: none recorded
    contents: set[str] = field(default_factory=set)  # a dataset's recorded content hashes


@dataclass
class Verdict:
    expected: Expected
    status: (
        str  # match | same content (a dataset made by other code or config) | differs | missing | unrecorded
    )
    detail: str

    def line(self) -> str:
        what = self.detail if self.status == "unrecorded" else f"{self.status} ({self.detail})"
        return f"{self.expected.kind} {self.expected.name}: {what}"


def records_dir(folder: str | Path) -> Path:
    """A report folder's records (<folder>/records), or `folder` itself when it is the records copy."""
    folder = Path(folder)
    for candidate in (folder / "records", folder):
        if (candidate / "grid.json").is_file():
            return candidate
    raise FileNotFoundError(
        f"{folder}: no grid.json here or in {folder / 'records'}; point at a registered report folder "
        "(e.g. docs/libero) or its records/"
    )


def grid_config(grid: dict, root: Path) -> BenchmarkConfig:
    """The grid a grid.json records, rooted at `root` (the rebuild's, not the recorded machine's)."""
    names = {f.name for f in dataclasses.fields(BenchmarkConfig)}
    values = {k: v for k, v in from_record(grid).items() if k in names}  # `horizons` was recorded: caps
    if "checkpoint_band" in values:
        values["checkpoint_band"] = tuple(values["checkpoint_band"])
    return BenchmarkConfig(**{**values, "root": str(root), "meta_dir": None})


def _compose(config_name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(REPO / "configs"), version_base="1.3"):
            cfg = compose(config_name, overrides=overrides, return_hydra_config=True)
            HydraConfig().set_config(cfg)
    finally:
        GlobalHydra.instance().clear()
    return cfg


def _collect_config(node, task: str, num_demos: int, out_path: str | None):
    """The CollectConfig a composed node gives for `task` (`out_path` None: the node's own)."""
    from omegaconf import OmegaConf

    from vla.data.collect import CollectConfig
    from vla.envs.config import env_config, for_task
    from vla.utils.config import build_dataclass

    names = [f.name for f in dataclasses.fields(CollectConfig) if f.name in node]
    plain = {
        k: OmegaConf.to_container(node[k], resolve=True) if OmegaConf.is_config(node[k]) else node[k]
        for k in names
    }
    plain["env"] = for_task(env_config(plain.get("env"), "env"), task).to_dict()
    plain |= {"num_demos": num_demos, **({"out_path": out_path} if out_path is not None else {})}
    return build_dataclass(CollectConfig, plain, "collect")


def _differing(want: dict, got: dict, prefix: str) -> list[str]:
    return [f"++{prefix}.{k}={_hydra_value(v)}" for k, v in want.items() if got.get(k) != v]


def _composed(argv: list[str], data_dir: Path) -> list[str]:
    """A command's overrides as composed here: the data dir absolute (the command writes it relative)."""
    return [f"paths.data_dir={data_dir}" if a.startswith("paths.data_dir=") else a for a in argv[2:]]


def data_step(train_argv: list[str], data_dir: Path) -> Step:
    """The collect_demos.py command that makes the datasets a training reads (its data.tasks, or env.task,
    data.num_demos), with the training's own collection settings (data.collect: env, seed, noise) where
    they differ from configs/collect.yaml's; checked by composing both."""
    overrides = [a for a in train_argv[2:] if not a.startswith(("hydra.", "ckpt_path="))]
    train = _compose("train", [*overrides, f"paths.data_dir={data_dir}"])
    tasks = list(train.data.tasks) if train.data.get("tasks") else [str(train.env.task)]
    pattern, num_demos = str(train.data.dataset_path), int(train.data.num_demos)
    outputs = {Path(pattern.format(task=t)).name: Path(pattern.format(task=t)) for t in tasks}
    argv = [
        "python",
        COLLECT_SCRIPT,
        f"env={train.hydra.runtime.choices.env}",
        f"tasks={_hydra_value(tasks)}",
    ]
    argv += [f"num_demos={num_demos}", f"paths.data_dir={portable_path(data_dir)}"]
    first = (tasks[0], num_demos, pattern.format(task=tasks[0]))
    as_first = [*_composed(argv, data_dir), f"env.task={tasks[0]}"]  # out_path resolves per task
    default = _collect_config(_compose("collect", as_first), tasks[0], num_demos, None)
    if default.out_path != first[2]:  # collect.yaml's out_path is not where the training reads
        argv.append("out_path=" + portable_path(pattern).replace("{task}", "${env.task}"))
    if train.data.get("collect") is None:
        return Step(
            "data", argv, outputs, "the training has no data.collect: collect.yaml's settings assumed"
        )
    want = _collect_config(train.data.collect, *first)
    got = _collect_config(_compose("collect", _composed(argv, data_dir)), *first)
    argv += _differing(dataclasses.asdict(want.env), dataclasses.asdict(got.env), "env")
    argv += _differing(dataclasses.asdict(want.noise), dataclasses.asdict(got.noise), "noise")
    argv += [f"seed={want.seed}"] if want.seed != got.seed else []
    argv.append(f"workers={want.workers}")
    got = _collect_config(_compose("collect", _composed(argv, data_dir)), *first)
    note = "" if got.manifest() == want.manifest() else "its settings differ from the training's data.collect"
    return Step("data", argv, outputs, note)


def rebuild_plan(records: Path, root: Path) -> list[Step]:
    """Data first (one collection per distinct dataset set), then every training of the grid, both
    writing under `root` (root/data, root/train/...)."""
    grid = json.loads((records / "grid.json").read_text())
    cfg = grid_config(grid, root)
    trains, data = [], {}
    for job in _training_jobs(cfg, sys.executable):
        argv = [*portable_argv(job.argv), f"paths.data_dir={portable_path(root / 'data')}"]
        trains.append(Step("train", argv, {job.name: job.done.parent}))
        step = data_step(job.argv, root / "data")
        data.setdefault(step.command(), step)
    return [*data.values(), *trains]


def expected(records: Path, root: Path, steps: list[Step]) -> list[Expected]:
    """What the records say the rebuild should give: every checkpoint an evaluation read (its recorded
    fingerprints; none for job files that kept mtimes) and every dataset a checkpoint cites (or, where no
    record cites any, every planned dataset with none)."""
    grid = json.loads((records / "grid.json").read_text())
    recorded_root = Path(grid["root"]) if os.path.isabs(grid["root"]) else REPO / grid["root"]
    checkpoints: dict[str, Expected] = {}
    datasets: dict[str, Expected] = {}
    for record in job_files(records).values():
        cites = record.get("cites") or {}
        for key, value in (record.get("inputs") or {}).items():
            name = portable_path(key, recorded_root) if os.path.isabs(key) else key
            path = resolve_portable(name, root) if name.startswith("<root>") else None
            entry = checkpoints.setdefault(name, Expected("checkpoint", name, path, set()))
            entry.fingerprints |= {value} if isinstance(value, str) else set()
            for cited in ((cites.get(key) or {}).get("made_from") or {}).get("datasets") or []:
                entry = datasets.setdefault(cited["name"], Expected("dataset", cited["name"], None, set()))
                entry.fingerprints |= {cited["fingerprint"]} - {None}
                entry.contents |= {cited.get("content")} - {None}
    planned = {name: path for s in steps if s.kind == "data" for name, path in s.outputs.items()}
    found = datasets or {name: Expected("dataset", name, None, set()) for name in planned}
    for name, entry in found.items():
        entry.path = planned.get(name)
    return [*(found[n] for n in sorted(found)), *(checkpoints[n] for n in sorted(checkpoints))]


def _fingerprint_of(kind: str, path: Path) -> tuple[str | None, str | None]:
    """(fingerprint, content hash) of a rebuilt file; a checkpoint has no separate content hash."""
    if kind == "checkpoint":
        from vla.persist.checkpoint import policy_fingerprint

        return policy_fingerprint(path), None
    from vla.data.hdf5 import read_provenance

    record = read_provenance(path) or {}
    return record.get("fingerprint"), record.get("content")


def compare(items: list[Expected]) -> list[Verdict]:
    """Each expected item against what is on disk now: match, differs, missing, or unrecorded."""
    verdicts = []
    for item in items:
        now, content = (
            _fingerprint_of(item.kind, item.path) if item.path and item.path.exists() else (None, None)
        )
        if not item.fingerprints:
            seen = f" (rebuilt: {now[:12]})" if now else ""
            verdicts.append(Verdict(item, "unrecorded", NO_FINGERPRINT + seen))
        elif item.path is None:
            verdicts.append(
                Verdict(item, "missing", "not under the grid's root: the rebuild does not make it")
            )
        elif not item.path.exists():
            verdicts.append(Verdict(item, "missing", f"not rebuilt yet ({item.path}; run with --run)"))
        elif now in item.fingerprints:
            verdicts.append(Verdict(item, "match", f"fingerprint {now[:12]}"))
        else:
            recorded = ", ".join(sorted(f[:12] for f in item.fingerprints))
            got = now[:12] if now else "none (the file records no provenance)"
            if content is not None and content in item.contents:
                detail = f"the episodes match (content {content[:12]}); made by another commit or collection config"
                verdicts.append(
                    Verdict(item, "same content", f"{detail}: recorded {recorded}, rebuilt {got}")
                )
                continue
            verdicts.append(Verdict(item, "differs", f"recorded {recorded}, rebuilt {got}"))
    return verdicts


def run_steps(steps: list[Step], runner: Callable[..., subprocess.CompletedProcess] = subprocess.run) -> None:
    """Run the plan in order from the checkout (a training whose run dir holds last.ckpt is skipped:
    delete it to train again); the first failure stops it, naming the command."""
    for step in steps:
        done = [p for p in step.outputs.values() if (p / "checkpoints" / "last.ckpt").exists()]
        if step.kind == "train" and done:
            print(f"skipped (already trained: {done[0] / 'checkpoints' / 'last.ckpt'}): {step.command()}")
            continue
        print(f"$ {step.command()}", flush=True)
        rc = runner([sys.executable, *step.argv[1:]], cwd=REPO).returncode
        if rc != 0:
            raise RuntimeError(f"rebuild: `{step.command()}` failed (exit {rc})")
