"""Where a report's numbers come from: the per-episode and per-replan CSVs of a run, and the descriptions
written beside them (grid.json of a benchmark, evaluation.json of an evaluation), loaded into plain data.

A benchmark root holds <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv; a single evaluation
(scripts/evaluate.py's output dir, or a training run's rollouts/epoch_NNN/) holds <task>/episodes.csv and
is read as a benchmark of one block. Episodes are paired on (condition, training seed, noise seed, task,
initial-state seed): within such a key every strategy started from the same state and perturbation.
"""

from __future__ import annotations

import gzip
import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from vla.eval.benchmark_records import (
    BLOCK_GLOB,
    Block,
    Episode,
    RecordsByCell,
    is_benchmark_root,
    load_benchmark,
)
from vla.eval.records import DESCRIPTION, read_description, read_episodes_csv, read_records_csv
from vla.utils.invocations import read_invocations
from vla.utils.io import atomic_dir, atomic_path


@dataclass
class Run:
    """Everything a report reads: the episodes and replans, what each strategy is, and the run's notes."""

    episodes: list[Episode]
    records: RecordsByCell
    strategies: dict[str, dict]  # name -> {kind, h, num_samples, ..., role: main | ablation}
    horizon: int
    meta_dir: Path | None = None  # where grid.json, invocations.json and perf/ are, if anywhere
    grid: dict | None = None
    invocations: list[dict] = field(default_factory=list)
    parts: list[str] | None = None  # the grid parts whose episodes are tabled (`report_parts`)


def load_evaluation(root: str | Path) -> Run:
    """One evaluation (<task>/episodes.csv and evaluation.json under `root`) as a benchmark of one block."""
    root = Path(root)
    files = sorted(root.glob("*/episodes.csv"))
    if not files:
        raise FileNotFoundError(f"no <task>/episodes.csv under {root}: point at an evaluation directory")
    description = _description(root / DESCRIPTION)
    block = Block("evaluation", "nominal", 0, 0)
    episodes, records = [], {}
    for path in files:
        episodes += [Episode(block, r) for r in read_episodes_csv(path)]
        rec = path.parent / "records.csv"
        if rec.exists():
            for strategy, recs in read_records_csv(rec).items():
                records[(block, path.parent.name, strategy)] = recs
    strategies = {n: {"role": "main", **d} for n, d in description["strategies"].items()}
    return Run(episodes, records, strategies, int(description["horizon"]))


def report_parts(root: str | Path, parts: dict, seed_set: str | None = None) -> list[str]:
    """The parts whose episodes a report tables: those of `seed_set`, by default the main seed set's (all
    of them, so that a report on a run in progress counts what is still to come) once any has records,
    else every part. The pilot's checkpoint sweep (parts naming a `checkpoint`) never: it evaluates other
    policies on the same states, and has a section of its own."""
    own = {n: p for n, p in parts.items() if not p.get("checkpoint")}
    if seed_set is not None:
        chosen = [n for n, p in own.items() if p.get("seed_set") == seed_set]
        if not chosen:
            raise ValueError(f"report_seed_set={seed_set}: no part of the grid runs on that seed set")
        return chosen
    main = [n for n, p in own.items() if p.get("seed_set") == "main"]
    started = any(any(Path(root, n).glob(BLOCK_GLOB[2:])) for n in main)
    return main if started else list(own)


def load_run(
    root: str | Path,
    seed_set: str | None = None,
    meta_dir: str | Path | None = None,
    parts: list[str] | None = None,
) -> Run:
    """A benchmark root (or the copy of its records beside a report), or a single evaluation; of a grid
    with seed sets, the parts `report_parts` names, or those in `parts` (a checkpoint sweep's or an
    instruction check's too, which a report leaves out). `meta_dir`: where the grid's grid.json and
    invocations.json are, when not in the root (a grid sharing another grid's root)."""
    root = Path(root)
    if not is_benchmark_root(root):
        return load_evaluation(root)
    meta = Path(meta_dir) if meta_dir is not None else _meta_of(root)
    grid = json.loads((meta / "grid.json").read_text()) if (meta / "grid.json").exists() else None
    seed_set = seed_set or (grid or {}).get("report_seed_set")  # a report's copy keeps the set it tabled
    if parts is not None and grid and set(parts) - set(grid["parts"]):
        unknown = sorted(set(parts) - set(grid["parts"]))
        raise ValueError(f"{root}: parts {unknown} are not among its grid's {sorted(grid['parts'])}")
    if parts is None and grid:
        parts = report_parts(root, grid["parts"], seed_set)
    episodes, records = load_benchmark(root, parts)
    log = meta / "invocations.json"
    invocations = read_invocations(log)
    strategies, horizon = dict((grid or {}).get("strategies") or {}), (grid or {}).get("horizon")
    for found in sorted(root.glob(f"*/*/seed*/noise*/{DESCRIPTION}")):  # what each evaluation job wrote
        description = read_description(found)
        horizon = horizon or description["horizon"]
        for name, desc in description["strategies"].items():
            strategies.setdefault(name, {"role": "main", **desc})
    if horizon is None or not strategies:
        raise ValueError(
            f"{root}: no strategy descriptions or policy horizon (grid.json 'strategies'/'horizon', or "
            f"<block>/{DESCRIPTION}); a report needs them to know what each strategy is"
        )
    return Run(episodes, records, strategies, int(horizon), meta, grid, invocations, parts)


def _meta_of(root: Path) -> Path:
    return root if (root / "grid.json").exists() or (root / "perf").exists() else root / "records"


def _description(path: Path) -> dict:
    if not path.exists():
        raise FileNotFoundError(
            f"{path} does not exist: scripts/evaluate.py and the rollout callback write it beside the records "
            f"(the policy horizon and what each strategy is); rerun the evaluation to get it"
        )
    return read_description(path)


def read_performance(perf_dir: Path | None) -> dict[str, dict | str]:
    """perf/*.json of the benchmark's measurements (scripts/bench_*.py) and perf/machine.txt."""
    if perf_dir is None or not perf_dir.is_dir():
        return {}
    out: dict[str, dict | str] = {}
    if (perf_dir / "machine.txt").exists():
        out["machine"] = (perf_dir / "machine.txt").read_text().strip()
    for name in ("bench_envs", "bench_train", "bench_inference"):
        if (perf_dir / f"{name}.json").exists():
            out[name] = json.loads((perf_dir / f"{name}.json").read_text())
    return out


def copy_records(
    root: str | Path, out_dir: str | Path, meta_dir: str | Path | None = None, seed_set: str | None = None
) -> Path:
    """The CSVs the report reads, gzip-compressed under <out_dir>/records with the same layout, so the
    report can be rebuilt from them (`scripts/report.py <out_dir>/records --out <out_dir>`), and each
    finished job's marker, so the copy put back under a root (with the same checkpoints) skips those jobs.
    The grid's grid.json and invocations.json come from `meta_dir` (default: `root`). With `seed_set`, only
    the parts that report tables and the pilot's are copied, and the copy's grid.json keeps the seed set
    (`report_seed_set`), so a rebuild from the copy tables the same parts."""
    root, final = Path(root), Path(out_dir) / "records"
    meta = Path(meta_dir) if meta_dir is not None else root
    with atomic_dir(
        final, "report records", overwrite=True, recognise=_is_records_copy, produces=_is_records_file
    ) as dest:
        _fill_records(root, dest, meta, seed_set)
    return final


def _is_records_file(name: str) -> bool:
    """A path a records copy writes (`_fill_records`): what a rebuild may replace of the previous copy,
    whose parts or seed set may differ from this one's."""
    parts = name.split("/")
    in_block = len(parts) >= 5 and parts[2].startswith("seed") and parts[3].startswith("noise")
    return name in ("grid.json", "invocations.json") or parts[0] == "perf" or in_block


def _is_records_copy(path: Path) -> bool:
    """A records copy written before output markers existed: block folders or a grid.json."""
    return (path / "grid.json").is_file() or any(path.glob("*/*/seed*/noise*"))


def _fill_records(root: Path, dest: Path, meta: Path, seed_set: str | None) -> None:
    grid = meta / "grid.json"
    record = json.loads(grid.read_text()) if grid.exists() else None
    parts = set(record["parts"]) if record else None
    if record and seed_set:
        pilot = {n for n, p in record["parts"].items() if p.get("seed_set") == "pilot"}
        parts = set(report_parts(root, record["parts"], seed_set)) | pilot
    for path in sorted(root.glob("*/*/seed*/noise*/*/*.csv*")) + sorted(
        root.glob(f"*/*/seed*/noise*/{DESCRIPTION}")
    ):
        if path.name.split(".")[0] not in ("episodes", "records", DESCRIPTION.split(".")[0]):
            continue
        if parts is not None and path.relative_to(root).parts[0] not in parts:
            continue
        target = dest / path.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.name == DESCRIPTION:
            shutil.copyfile(path, target)
            continue
        target = target if target.name.endswith(".gz") else target.with_name(target.name + ".gz")
        with atomic_path(target) as tmp:
            if path.name.endswith(".gz"):
                shutil.copyfile(path, tmp)
            else:
                with open(path, "rb") as src, gzip.GzipFile(tmp, "wb", mtime=0) as out:
                    shutil.copyfileobj(src, out)
    for marker in sorted(root.glob("*/*/seed*/noise*/metrics*.json")):  # done markers and job files: the
        if parts is None or marker.relative_to(root).parts[0] in parts:  # copy, put back, resumes the grid
            target = dest / marker.relative_to(root)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(marker, target)
    for name in ("perf", "grid.json", "invocations.json"):  # what the header and Performance section read
        src = (root if name == "perf" else meta) / name
        if src.is_dir():
            shutil.copytree(src, dest / name, dirs_exist_ok=True)
        elif src.exists():
            shutil.copyfile(src, dest / name)
    if record and seed_set:
        with atomic_path(dest / "grid.json") as tmp:
            tmp.write_text(json.dumps({**record, "report_seed_set": seed_set}, indent=1))
