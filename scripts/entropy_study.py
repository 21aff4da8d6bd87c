"""Why AAC's action entropy falls along the chunk: `python scripts/entropy_study.py [task=Lift] [variants=...]`.

Trains one policy per candidate cause with the benchmark's recipe (resumable; configs/entropy_study.yaml),
then probes them and the benchmark's own policy on the same demonstration states at several flow-step
counts, and writes results.md, probe.json and a figure to out_dir.
"""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from vla.eval.entropy_probe import run_probe, study_jobs
from vla.report.probe import write_probe_report
from vla.scheduler import run_jobs
from vla.utils.cli import run_cli


@hydra.main(version_base="1.3", config_path="../configs", config_name="entropy_study")
def main(cfg: DictConfig) -> None:
    variants = {} if cfg.variants is None else OmegaConf.to_container(cfg.variants, resolve=True)
    jobs = study_jobs(cfg.root, cfg.task, cfg.experiment, variants, cfg.dataset, cfg.seed)
    if jobs:
        run_jobs(jobs, Path(cfg.root), 1, ThreadPoolExecutor(max_workers=1))
    checkpoints = {"benchmark": cfg.baseline}
    checkpoints |= {n: str(Path(cfg.root) / "train" / n / "checkpoints" / cfg.checkpoint) for n in variants}
    missing = [f"{n}: {p}" for n, p in checkpoints.items() if not Path(p).exists()]
    if missing:
        raise FileNotFoundError("no checkpoint to probe for " + "; ".join(missing))
    result = run_probe(
        checkpoints,
        cfg.dataset,
        num_states=cfg.num_states,
        num_samples=cfg.num_samples,
        flow_steps=list(cfg.flow_steps),
        seed=cfg.seed,
        progress=cfg.progress,
    )
    title = f"Entropy study: {cfg.task} ({cfg.checkpoint})"
    print(write_probe_report(result, cfg.out_dir, title).read_text())


if __name__ == "__main__":
    run_cli(main)
