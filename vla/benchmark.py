"""The benchmark grid behind scripts/benchmark.py: train one policy per training seed, then evaluate every
checkpoint under every condition and policy noise seed, paired across strategies, and write the report.

Each unit of work is a `scripts/train.py` or `scripts/evaluate.py` subprocess with its own log, run `jobs`
at a time. The grid is resumable at every level: a finished job leaves a marker and is skipped, an
interrupted training resumes from its last.ckpt, an interrupted evaluation from its saved (task, strategy)
parts. Layout under `root`:

    train/seed<T>/checkpoints/last.ckpt
    <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv, records.csv   (one dir per grid part)
    logs/<job>.log

Within one (training seed, noise seed) block, every strategy meets the same initial states; blocks draw
different initial states (`eval_seed`), so all pairs of a cell are independent.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from vla.protocol import block_seed, deviations, read_registration
from vla.utils.io import atomic_path

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class GridPart:
    """One evaluated slice of the grid: these strategy config groups on these tasks and conditions."""

    strategies: list[str]  # configs/strategy/<name>.yaml groups
    tasks: list[str]
    conditions: list[str]  # keys of BenchmarkConfig.conditions
    train_seeds: list[int]
    noise_seeds: list[int]
    episodes: int  # per (task, strategy, training seed, noise seed) block
    seed_set: str | None = None  # pilot | main | confirm (vla.protocol.SEED_ROOTS); None: the legacy seeds

    def __post_init__(self) -> None:
        for name in ("strategies", "tasks", "conditions", "train_seeds", "noise_seeds"):
            if not getattr(self, name):
                raise ValueError(f"benchmark grid: `{name}` must list at least one entry")
        if self.episodes < 1:
            raise ValueError(f"benchmark grid: episodes must be >= 1, got {self.episodes}")
        if self.seed_set is not None:
            block_seed(self.seed_set, 0, 0)  # a clear error for an unknown set


@dataclass
class BenchmarkConfig:
    root: str
    experiment: str  # configs/experiment/<name>.yaml: the policy
    parts: dict[str, GridPart]  # name -> a slice of the grid; evaluated under <root>/<name>/
    conditions: dict[str, dict | None]  # name -> vla.envs.perturb.PerturbationConfig fields (None: nominal)
    horizons: dict[str, int] = field(default_factory=dict)  # per-task rollout caps
    train_overrides: list[str] = field(default_factory=list)
    eval_overrides: list[str] = field(default_factory=list)
    jobs: int = 2  # subprocesses at once (each one single-threaded)
    num_envs: int = 4  # envs batched in one evaluation process
    ablation_groups: list[str] = field(default_factory=lambda: ["aac_ablation"])  # tabled apart in the report
    primary: list[dict] = field(
        default_factory=list
    )  # the registered primary tests: {name, comparison, test}
    choices: dict = field(default_factory=dict)  # values chosen on pilot states (best h, checkpoints, alpha)
    registration: str | None = None  # docs/preregistration.md: main parts must match it
    launcher: str = (
        "local"  # local: subprocesses here, `jobs` at a time; slurm: one SLURM job each (submitit)
    )
    slurm: dict = field(default_factory=dict)  # submitit executor parameters, e.g. {timeout_min: 240}
    reference_grid: str | None = "full"  # configs/grid/<name>.yaml that the report's grid table compares with

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("benchmark: `parts` must name at least one slice of the grid")
        self.parts = {
            name: part if isinstance(part, GridPart) else GridPart(**part)
            for name, part in self.parts.items()
        }
        for name, part in self.parts.items():
            if name in ("train", "logs"):
                raise ValueError(f"benchmark parts.{name}: the name is reserved for {name}/ under root")
            unknown = [c for c in part.conditions if c not in self.conditions]
            if unknown:
                raise ValueError(
                    f"benchmark parts.{name}.conditions: {unknown} not among conditions {list(self.conditions)}"
                )
        owner: dict[tuple, str] = {}
        for name, part in self.parts.items():  # a block evaluated twice would be counted twice
            for cell in itertools.product(
                part.conditions, part.tasks, part.train_seeds, part.noise_seeds, part.strategies
            ):
                if cell in owner:
                    raise ValueError(
                        f"benchmark parts.{name} and parts.{owner[cell]} both evaluate (condition, task, "
                        f"training seed, noise seed, strategies) = {cell}"
                    )
                owner[cell] = name
        if self.launcher not in ("local", "slurm"):
            raise ValueError(f"benchmark launcher must be 'local' or 'slurm', got {self.launcher!r}")
        if self.jobs < 1 or self.num_envs < 1:
            raise ValueError(f"benchmark jobs and num_envs must be >= 1, got {self.jobs} and {self.num_envs}")

    @property
    def train_seeds(self) -> list[int]:
        return sorted({s for part in self.parts.values() for s in part.train_seeds})


def benchmark_config(cfg) -> BenchmarkConfig:
    """The typed grid from a composed configs/benchmark.yaml (only its grid keys are resolved)."""
    from omegaconf import OmegaConf

    from vla.utils.config import build_dataclass

    keys = ("root", "experiment", "parts", "conditions", "horizons", "train_overrides", "eval_overrides")
    optional = ("primary", "choices", "registration", "launcher", "slurm")
    plain = {
        k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k]
        for k in (*keys, *(k for k in optional if cfg.get(k) is not None))
    }
    return build_dataclass(
        BenchmarkConfig, {**plain, "jobs": cfg.jobs, "num_envs": cfg.num_envs}, "benchmark"
    )


@dataclass
class Job:
    name: str
    argv: list[str]
    done: Path  # exists once the job has finished
    after: list[str] = field(default_factory=list)  # jobs that must finish first


def eval_seed(train_seed: int, noise_seed: int, seed_set: str | None = None) -> int:
    """The initial-state seed of a (training seed, noise seed) block: distinct blocks, distinct states, and
    disjoint pilot / main / confirmatory sets (`vla.protocol.block_seed`). No set: the seeds of the grids
    run before seed sets existed."""
    if seed_set is not None:
        return block_seed(seed_set, train_seed, noise_seed)
    return 1000 * (train_seed + 1) + noise_seed


def checkpoint_dir(root: Path, train_seed: int) -> Path:
    return root / "train" / f"seed{train_seed}"


def _hydra_value(value) -> str:
    """A Python value as a Hydra override value (dicts and lists in Hydra's grammar)."""
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "{" + ",".join(f"{k}:{_hydra_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    return str(value)


def plan(cfg: BenchmarkConfig, python: str = sys.executable) -> list[Job]:
    """Every job of the grid, trainings first, then the parts' evaluations in their config order."""
    root = Path(cfg.root)
    jobs: list[Job] = []
    for seed in cfg.train_seeds:
        out = checkpoint_dir(root, seed)
        argv = [python, str(ROOT / "scripts/train.py"), f"experiment={cfg.experiment}", f"seed={seed}"]
        argv += [f"hydra.run.dir={out}", *cfg.train_overrides]
        jobs.append(Job(f"train_seed{seed}", argv, out / "done.json"))
    for kind, part in cfg.parts.items():
        for condition in part.conditions:
            for seed in part.train_seeds:
                for noise in part.noise_seeds:
                    out = root / kind / condition / f"seed{seed}" / f"noise{noise}"
                    ckpt = checkpoint_dir(root, seed) / "checkpoints" / "last.ckpt"
                    argv = [
                        python,
                        str(ROOT / "scripts/evaluate.py"),
                        f"ckpt_path={ckpt}",
                        f"output_dir={out}",
                        f"strategy={_hydra_value(part.strategies)}",
                        f"tasks={_hydra_value(part.tasks)}",
                        f"num_episodes={part.episodes}",
                        f"seed={eval_seed(seed, noise, part.seed_set)}",
                        f"noise_seed={noise}",
                        f"num_envs={cfg.num_envs}",
                        f"perturbation={_hydra_value(cfg.conditions[condition])}",
                        "torch_threads=1",
                        "progress=false",
                    ]
                    caps = {t: h for t, h in cfg.horizons.items() if t in part.tasks}
                    if caps:
                        argv.append(f"horizons={_hydra_value(caps)}")
                    argv += cfg.eval_overrides
                    name = f"{kind}_{condition}_seed{seed}_noise{noise}"
                    jobs.append(Job(name, argv, out / "metrics.json", after=[f"train_seed{seed}"]))
    return jobs


def _job_file(job: Job) -> Path:
    return job.done.parent / f"{job.done.stem}.job.json"


def is_done(job: Job) -> bool:
    """Finished, with the same command line: a job whose settings changed since is run again (evaluations
    then resume their unchanged (task, strategy) parts by key)."""
    if not job.done.exists():
        return False
    recorded = _job_file(job)
    if not recorded.exists():  # finished before job files were kept
        return True
    return json.loads(recorded.read_text())["argv"][1:] == job.argv[1:]  # the interpreter may differ


def _resume_training(job: Job) -> list[str]:
    last = job.done.parent / "checkpoints" / "last.ckpt"
    return [*job.argv, f"ckpt_path={last}"] if last.exists() else job.argv


def run_job(job: Job, log_dir: Path) -> float:
    """Run one job to completion (its log in `log_dir/<name>.log`); seconds taken. Raises on failure."""
    argv = _resume_training(job) if job.name.startswith("train_") else job.argv
    log_dir.mkdir(parents=True, exist_ok=True)
    log = log_dir / f"{job.name}.log"
    start = time.time()
    with open(log, "a") as f:
        f.write(f"$ {shlex.join(argv)}\n")
        f.flush()
        rc = subprocess.call(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)
    seconds = time.time() - start
    if rc != 0:
        raise RuntimeError(f"benchmark job {job.name} failed (exit {rc}); see {log}")
    if job.name.startswith("train_"):
        with atomic_path(job.done) as tmp:
            tmp.write_text(json.dumps({"seconds": seconds}))
    if not job.done.exists():
        raise RuntimeError(f"benchmark job {job.name} exited 0 but left no {job.done}; see {log}")
    with atomic_path(_job_file(job)) as tmp:
        tmp.write_text(json.dumps({"argv": job.argv, "seconds": round(seconds)}))
    return seconds


def perf_jobs(cfg: BenchmarkConfig, python: str = sys.executable) -> list[Job]:
    """The Performance section's measurements (scripts/bench_*.py; each prints a JSON last line)."""
    perf = Path(cfg.root) / "perf"
    ckpt = checkpoint_dir(Path(cfg.root), cfg.train_seeds[0]) / "checkpoints" / "last.ckpt"
    scripts = {
        "bench_envs": ["scripts/bench_envs.py", "--task", "Lift", "--steps", "200"],
        "bench_inference": ["scripts/bench_inference.py", "--ckpt", str(ckpt), "--threads", "1"],
        "bench_train": ["scripts/bench_train.py", "--steps", "30"],
    }
    return [
        Job(name, [python, str(ROOT / a[0]), *a[1:]], perf / f"{name}.json") for name, a in scripts.items()
    ]


def run_perf(cfg: BenchmarkConfig) -> None:
    """One benchmark at a time, after the rollouts (timings on a busy machine would mislead)."""
    from vla.utils.machine import machine_description

    perf = Path(cfg.root) / "perf"
    perf.mkdir(parents=True, exist_ok=True)
    for job in perf_jobs(cfg):
        if job.done.exists():
            continue
        with atomic_path(perf / "machine.txt") as tmp:  # the machine of the measurements made now
            tmp.write_text(machine_description())
        tqdm.write(f"measuring {job.name}")
        out = subprocess.run(job.argv, capture_output=True, text=True, cwd=ROOT)
        log = Path(cfg.root) / "logs" / f"{job.name}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text(out.stdout + out.stderr)
        last = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ""
        if out.returncode != 0 or not last.startswith("{"):
            tqdm.write(f"FAILED {job.name} (exit {out.returncode}); see {log}")
            continue
        with atomic_path(job.done) as tmp:
            tmp.write_text(last)


def _first_done(running: dict, poll_s: float = 0.5):
    """The first finished of thread futures or submitit jobs (both have done())."""
    while True:
        for handle in running:
            if handle.done():
                return handle
        time.sleep(poll_s)


def describe_grid(cfg: BenchmarkConfig) -> dict:
    """What the report needs to know beyond the records, read from the configs now: every strategy's kind
    and parameters with its group and role (main or ablation), and the reference grid's parts."""
    from omegaconf import OmegaConf

    from vla.inference.base import describe_strategy_config

    strategies = {}
    for group in dict.fromkeys(g for part in cfg.parts.values() for g in part.strategies):
        nodes = OmegaConf.to_container(OmegaConf.load(ROOT / "configs" / "strategy" / f"{group}.yaml"))
        for name, node in nodes.get("strategies", {}).items():
            role = "ablation" if group in cfg.ablation_groups else "main"
            strategies[name] = {"group": group, "role": role, **describe_strategy_config(node)}
    reference = None
    if cfg.reference_grid:
        grid = OmegaConf.load(ROOT / "configs" / "grid" / f"{cfg.reference_grid}.yaml")
        reference = OmegaConf.to_container(grid, resolve=False)["parts"]
    return {"strategies": strategies, "reference_parts": reference}


def grid_record(cfg: BenchmarkConfig) -> dict:
    """The grid as run (what grid.json holds), with `describe_grid` and, when a registration is named, the
    deviations from it."""
    record = {**dataclasses.asdict(cfg), **describe_grid(cfg)}
    if cfg.registration:
        path = Path(cfg.registration)
        if not path.exists():
            raise FileNotFoundError(f"registration={path} does not exist: write it with register=true first")
        record["deviations"] = deviations(read_registration(path), record)
    return record


def save_grid(cfg: BenchmarkConfig, allow_deviations: bool = False) -> Path:
    """<root>/grid.json: `grid_record`. A run that deviates from its registration is refused unless
    `allow_deviations` (then the report lists each deviation): the protocol starts such a main run again
    on fresh seeds instead."""
    record = grid_record(cfg)
    if record.get("deviations") and not allow_deviations:
        raise ValueError(
            f"the grid deviates from its registration {cfg.registration}:\n  "
            + "\n  ".join(record["deviations"])
            + "\nrestore the registered design, or start the main run again on a fresh seed set and register "
            "it anew (allow_deviations=true runs it anyway and reports every deviation)"
        )
    path = Path(cfg.root) / "grid.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=1))
    return path


def make_executor(cfg: BenchmarkConfig):
    """What runs the jobs: threads that each start a subprocess here, or submitit (`launcher=slurm`, from
    the `cluster` extra) that sends each job to SLURM. Both return handles with done() and result()."""
    if cfg.launcher == "local":
        return ThreadPoolExecutor(max_workers=cfg.jobs)
    try:
        import submitit
    except ImportError as err:
        raise ImportError("launcher=slurm needs submitit: pip install -e '.[cluster]'") from err
    executor = submitit.AutoExecutor(folder=Path(cfg.root) / "submitit")
    executor.update_parameters(**{"timeout_min": 240, "cpus_per_task": 1, **cfg.slurm})
    return executor


def run(cfg: BenchmarkConfig, allow_deviations: bool = False, executor=None) -> dict[str, float]:
    """Run every job not yet done, `cfg.jobs` at a time, dependencies first; {job: seconds} of those run.
    The skip and resume rules are the jobs' own (`is_done`, resumed trainings and evaluations), whatever
    `executor` (default `make_executor(cfg)`) runs them."""
    jobs = plan(cfg)
    save_grid(cfg, allow_deviations)
    log_dir = Path(cfg.root) / "logs"
    todo = [j for j in jobs if not is_done(j)]
    done = {j.name for j in jobs if is_done(j)}
    print(f"benchmark: {len(jobs)} jobs, {len(done)} already done, {len(todo)} to run; logs in {log_dir}")
    timings: dict[str, float] = {}
    failed: dict[str, str] = {}
    bar = tqdm(total=len(todo), desc="benchmark jobs")
    pool = executor if executor is not None else make_executor(cfg)
    with contextlib.ExitStack() as stack:
        if isinstance(pool, ThreadPoolExecutor):
            stack.enter_context(pool)
        running: dict = {}
        while todo or running:
            ready = [j for j in todo if all(a in done for a in j.after)]
            blocked = [j for j in todo if any(a in failed for a in j.after)]
            for j in blocked:
                todo.remove(j)
                failed[j.name] = "a job it depends on failed"
                bar.update(1)
            for j in ready[: cfg.jobs - len(running)]:
                todo.remove(j)
                if is_done(j):  # finished meanwhile (another invocation on the same root)
                    done.add(j.name)
                    bar.update(1)
                    continue
                running[pool.submit(run_job, j, log_dir)] = j
            if not running:
                if any(all(a in done for a in j.after) for j in todo):
                    continue  # some were skipped as done meanwhile: launch the next ones
                break
            finished = _first_done(running)
            job = running.pop(finished)
            try:
                timings[job.name] = finished.result()
                done.add(job.name)
                tqdm.write(f"done {job.name} in {timings[job.name]:.0f} s")
            except Exception as err:  # one failed job does not stop the independent ones
                failed[job.name] = str(err)
                tqdm.write(f"FAILED {job.name}: {err}")
            bar.update(1)
    bar.close()
    timing_file = Path(cfg.root) / "timings.json"
    previous = json.loads(timing_file.read_text()) if timing_file.exists() else {}
    with atomic_path(timing_file) as tmp:
        tmp.write_text(json.dumps({**previous, **timings}, indent=1))
    if failed:
        raise RuntimeError("benchmark jobs failed:\n" + "\n".join(f"  {k}: {v}" for k, v in failed.items()))
    return timings
