"""Collect scripted-expert demos into robomimic-format HDF5: `python scripts/collect_demos.py [overrides]`.

    python scripts/collect_demos.py num_demos=100 workers=2          # env.task (Lift) -> data/demos/Lift.hdf5
    python scripts/collect_demos.py tasks=[Lift,Stack] num_demos=50  # one file per task

Resumable (shards under `<out_path>.parts/`) and atomic; see `vla.data.collect`.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from vla.data.collect import CollectConfig, collect_demos
from vla.envs import get_task
from vla.envs.config import env_config, for_task
from vla.utils.cli import run_cli
from vla.utils.config import build_dataclass, to_plain

COLLECT_KEYS = ("num_demos", "out_path", "workers", "seed", "noise", "max_attempts_factor", "mix_versions")
TOP_LEVEL_KEYS = {"env", "paths", "task_name", "tasks", "progress", *COLLECT_KEYS}


def build_configs(cfg: DictConfig) -> list[CollectConfig]:
    """One CollectConfig per task; `out_path` is resolved with each task's `env.task`."""
    unknown = sorted(set(cfg.keys()) - TOP_LEVEL_KEYS)
    if unknown:
        raise ValueError(
            f"config 'collect' has unknown key(s) {unknown}; it accepts {sorted(TOP_LEVEL_KEYS)}"
        )
    tasks = to_plain(cfg.tasks)
    if tasks is None:
        tasks = [cfg.env.task]
    elif isinstance(tasks, str):
        tasks = [tasks]
    if not tasks:
        raise ValueError("config 'collect.tasks' is empty: list task names, or null for env.task")
    configs = []
    base = env_config(cfg.env, "env")
    for task in tasks:
        get_task(task)  # a clear error for an unknown name
        task_cfg = copy.deepcopy(cfg)
        task_cfg.env.task = task  # out_path resolves with it
        plain = {key: to_plain(task_cfg[key]) for key in COLLECT_KEYS}
        plain["env"] = for_task(base, task).to_dict()  # a `tasks` entry may be another kind's
        configs.append(build_dataclass(CollectConfig, plain, "collect"))
    paths = [str(Path(c.out_path).resolve()) for c in configs]
    if len(set(paths)) != len(paths):
        raise ValueError(
            f"tasks {tasks} would share out_path {configs[0].out_path!r}: make out_path depend on ${{env.task}}"
        )
    return configs


def run(cfg: DictConfig) -> list[dict]:
    configs = build_configs(cfg)
    summaries = []
    for ccfg in configs:
        start = time.perf_counter()
        result = collect_demos(ccfg, progress=bool(cfg.progress))
        summary = {
            "task": ccfg.env.task,
            "demos": result.num_demos,
            "failed_attempts": result.num_failed,
            "mean_length": result.mean_length,
            "path": str(result.path.resolve()),
            "wall_s": time.perf_counter() - start,
        }
        summaries.append(summary)
        print(
            f"{summary['task']}: {summary['demos']} demos, {summary['failed_attempts']} failed attempts, "
            f"mean length {summary['mean_length']:.1f} steps, {summary['wall_s']:.1f} s -> {summary['path']}",
            flush=True,
        )
    if len(summaries) > 1:
        total = sum(s["demos"] for s in summaries)
        wall = sum(s["wall_s"] for s in summaries)
        print(f"total: {total} demos over {len(summaries)} tasks in {wall:.1f} s", flush=True)
    output_dir = Path(to_plain(cfg.paths.output_dir))
    output_dir.mkdir(parents=True, exist_ok=True)
    (output_dir / "collect_summary.json").write_text(json.dumps(summaries, indent=1))
    return summaries


@hydra.main(version_base="1.3", config_path="../configs", config_name="collect")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    run_cli(main)
