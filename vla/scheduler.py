"""Jobs as subprocesses, run a few at a time with dependencies, skipped when done and resumed when not:
the machinery behind scripts/benchmark.py, on this machine (threads) or on SLURM (submitit)."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from vla.utils.fingerprint import portable_argv, portable_path, resolve_portable
from vla.utils.io import atomic_path
from vla.utils.pylogger import get_logger

log = get_logger(__name__)

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Job:
    name: str
    argv: list[str]
    done: Path  # exists once the job has finished
    after: list[str] = field(default_factory=list)  # jobs that must finish first
    inputs: list[Path] = field(default_factory=list)  # files it reads (a checkpoint): rewritten -> run again
    root: Path | None = None  # the grid's output root: its job file writes paths under it as <root>/...


def _job_file(job: Job) -> Path:
    return job.done.parent / f"{job.done.stem}.job.json"


def _fingerprints(paths: list[Path]) -> dict[str, str]:
    """The fingerprint of each existing input (a checkpoint's weights, a pretrained directory's files): a
    checkpoint trained again to the same weights (a deterministic retraining on a fresh machine) leaves
    its evaluations done; different weights rerun them."""
    from vla.persist.checkpoint import policy_fingerprint  # torch: only when a job has inputs

    return {str(p): policy_fingerprint(p) for p in paths if p.exists()}


def _same_inputs(recorded: dict, root: Path | None) -> bool:
    """The recorded inputs (paths as written, absolute in older job files) still hold what they held."""
    paths = {key: resolve_portable(key, root) for key in recorded}
    if all(isinstance(v, int) for v in recorded.values()):  # job files that kept mtimes (older runs)
        return recorded == {k: p.stat().st_mtime_ns for k, p in paths.items() if p.exists()}
    now = _fingerprints([p for p in paths.values() if p.exists()])
    return recorded == {k: now[str(p)] for k, p in paths.items() if str(p) in now}


def job_record(job: Job, seconds: float) -> dict:
    """A finished job's file: its command and inputs with paths under the root and the checkout relative
    (never this machine's absolute paths), each input's fingerprint and what that input cites of its own
    making (`vla.persist.checkpoint.cite_checkpoint`: datasets, commit, training command)."""
    from vla.persist.checkpoint import cite_checkpoint  # torch: only when a job has inputs

    cited = {portable_path(p, job.root): cite_checkpoint(p) for p in job.inputs if p.exists()}
    return {
        "argv": portable_argv(job.argv, job.root),
        "seconds": round(seconds),
        "inputs": {k: c["fingerprint"] for k, c in cited.items()},
        "cites": cited,
    }


def is_done(job: Job) -> bool:
    """Finished, with the same command line and the same input files: a job whose settings changed, or
    whose checkpoint was trained again to other weights, is run again (evaluations then resume their
    unchanged (task, strategy) parts by key)."""
    if not job.done.exists():
        return False
    recorded = _job_file(job)
    if not recorded.exists():  # finished before job files were kept
        return True
    info = json.loads(recorded.read_text())
    if not _same_command(info["argv"], job):
        return False
    return "inputs" not in info or _same_inputs(info["inputs"], job.root)


def _is_training(job: Job) -> bool:
    return job.name.startswith("train_")


def _started_file(job: Job) -> Path:
    return job.done.parent / f"{job.done.stem}.started.json"


def _same_command(recorded: list[str], job: Job) -> bool:
    return portable_argv(recorded, job.root)[1:] == portable_argv(job.argv, job.root)[1:]  # any interpreter


def _resume_training(job: Job) -> list[str]:
    """A training's command, resuming from its `last.ckpt` when the run there was started by this same
    command. A folder whose run another command started (a grid whose training settings changed) is
    refused once it has left a checkpoint: resuming it would go on with another run's weights and schedule,
    and training afresh would overwrite the checkpoints its evaluations read."""
    out = job.done.parent
    last = out / "checkpoints" / "last.ckpt"
    # the finished run's file speaks for the folder; the started one only when none finished
    record = next((r for r in (_job_file(job), _started_file(job)) if r.exists()), None)
    before = json.loads(record.read_text())["argv"] if record is not None and last.exists() else None
    if before is not None and not _same_command(before, job):
        raise RuntimeError(
            f"benchmark job {job.name}: {out} holds a training started by another command "
            f"({shlex.join(before[1:])}), not this one ({shlex.join(portable_argv(job.argv, job.root)[1:])}):"
            " move that folder away (its checkpoints and the evaluations that read them) to train here"
        )
    with atomic_path(_started_file(job)) as tmp:
        tmp.write_text(json.dumps({"argv": portable_argv(job.argv, job.root)}))
    return [*job.argv, f"ckpt_path={last}"] if last.exists() else job.argv


THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")


def threads_per_job(max_running: int) -> int:
    """The cores of this machine shared out among the jobs that run at once. Two trainings on torch's
    default (every core each) ran 3 steps/s each here, against 20 alone and 13 on one thread beside
    another: the threads of one spin while the other's hold the cores."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, cores // max(1, max_running))


def job_environment(job: Job, threads: int | None) -> dict[str, str] | None:
    """A training's environment with `threads` torch threads (evaluations name theirs, torch_threads=1),
    unless the user set them: None keeps the inherited one. The weights do not depend on it (a libero_goal
    training gave one fingerprint on 1 and 2 threads), so a job's identity leaves it out."""
    if threads is None or not _is_training(job) or any(v in os.environ for v in THREAD_VARIABLES):
        return None
    return {**os.environ, **{v: str(threads) for v in THREAD_VARIABLES}}


def run_job(job: Job, log_dir: Path, threads: int | None = None) -> float:
    """Run one job to completion (its log in `log_dir/<name>.log`); seconds taken. Raises on failure.
    `threads`: a training's torch threads (`threads_per_job`), None for torch's default."""
    argv = _resume_training(job) if _is_training(job) else job.argv
    log_dir.mkdir(parents=True, exist_ok=True)
    log = log_dir / f"{job.name}.log"
    start = time.time()
    with open(log, "a") as f:
        f.write(f"$ {shlex.join(argv)}\n")
        f.flush()
        env = job_environment(job, threads)
        rc = subprocess.call(argv, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
    seconds = time.time() - start
    if rc != 0:
        raise RuntimeError(f"benchmark job {job.name} failed (exit {rc}); see {log}")
    if _is_training(job):
        with atomic_path(job.done) as tmp:
            tmp.write_text(json.dumps({"seconds": seconds}))
    if not job.done.exists():
        raise RuntimeError(f"benchmark job {job.name} exited 0 but left no {job.done}; see {log}")
    with atomic_path(_job_file(job)) as tmp:
        tmp.write_text(json.dumps(job_record(job, seconds)))
    return seconds


def _first_done(running: dict, poll_s: float = 0.5):
    """The first finished of thread futures or submitit jobs (both have done())."""
    while True:
        for handle in running:
            if handle.done():
                return handle
        time.sleep(poll_s)


def make_executor(launcher: str, jobs: int, root: Path, slurm: dict | None = None):
    """What runs the jobs: threads that each start a subprocess here, or submitit (`launcher=slurm`, from
    the `cluster` extra) that sends each job to SLURM. Both return handles with done() and result()."""
    if launcher == "local":
        return ThreadPoolExecutor(max_workers=jobs)
    try:
        import submitit
    except ImportError as err:
        raise ImportError("launcher=slurm needs submitit: pip install -e '.[cluster]'") from err
    executor = submitit.AutoExecutor(folder=root / "submitit")
    executor.update_parameters(**{"timeout_min": 240, "cpus_per_task": 1, **(slurm or {})})
    return executor


def save_timing(root: Path, job: str, seconds: float) -> None:
    """Add a finished job's seconds to root/timings.json at once, so a run killed later keeps them."""
    timing_file = root / "timings.json"
    previous = json.loads(timing_file.read_text()) if timing_file.exists() else {}
    with atomic_path(timing_file) as tmp:
        tmp.write_text(json.dumps({**previous, job: seconds}, indent=1))


def run_jobs(jobs: list[Job], root: Path, max_running: int, pool) -> dict[str, float]:
    """Every job not yet done, at most `max_running` at once, each after those it depends on; one failed
    job stops only those that depend on it. {job: seconds} of those run; raises at the end on failures.
    On this machine (a thread pool) each training gets its share of the cores (`threads_per_job`)."""
    log_dir = root / "logs"
    todo = [j for j in jobs if not is_done(j)]
    done = {j.name for j in jobs if is_done(j)}
    log.info(f"benchmark: {len(jobs)} jobs, {len(done)} already done, {len(todo)} to run; logs in {log_dir}")
    timings: dict[str, float] = {}
    failed: dict[str, str] = {}
    threads = threads_per_job(max_running) if isinstance(pool, ThreadPoolExecutor) else None
    bar = tqdm(total=len(todo), desc="benchmark jobs")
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
            for j in ready[: max_running - len(running)]:
                todo.remove(j)
                if is_done(j):  # finished meanwhile (another invocation on the same root)
                    done.add(j.name)
                    bar.update(1)
                    continue
                running[pool.submit(run_job, j, log_dir, threads)] = j
            if not running:
                if any(all(a in done for a in j.after) for j in todo):
                    continue  # some were skipped as done meanwhile: launch the next ones
                break
            finished = _first_done(running)
            job = running.pop(finished)
            try:
                timings[job.name] = finished.result()
            except Exception as err:  # one failed job does not stop the independent ones
                failed[job.name] = str(err)
                tqdm.write(f"FAILED {job.name}: {err}")
            else:
                done.add(job.name)
                tqdm.write(f"done {job.name} in {timings[job.name]:.0f} s")
                try:  # bookkeeping: a timings file that cannot be written fails no job
                    save_timing(root, job.name, timings[job.name])
                except (OSError, ValueError) as err:
                    tqdm.write(f"warning: {root / 'timings.json'}: {job.name}'s seconds not saved ({err})")
            bar.update(1)
    bar.close()
    if failed:
        raise RuntimeError("benchmark jobs failed:\n" + "\n".join(f"  {k}: {v}" for k, v in failed.items()))
    return timings
