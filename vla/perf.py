"""The benchmark's Performance section: machine measurements (scripts/bench_*.py, each printing a JSON
last line) made one at a time after the rollouts, so that no timing is taken on a busy machine."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tqdm.auto import tqdm

from vla.benchmark import ROOT, BenchmarkConfig, block_checkpoint
from vla.scheduler import Job
from vla.utils.io import atomic_path


def perf_jobs(cfg: BenchmarkConfig, python: str = sys.executable) -> list[Job]:
    """The Performance section's measurements (scripts/bench_*.py; each prints a JSON last line)."""
    perf = Path(cfg.root) / "perf"
    ckpt = block_checkpoint(cfg, cfg.train_seeds[0], next(iter(cfg.policies), None))
    env = [o for o in cfg.eval_overrides if o.startswith("env=")]  # a pixel policy needs its cameras
    scripts = {
        "bench_envs": ["scripts/bench_envs.py", "--task", "Lift", "--steps", "200"],
        "bench_inference": ["scripts/bench_inference.py", "--ckpt", str(ckpt), "--threads", "1", *env],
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
