"""Success rate and episode length of each scripted expert over seeded episodes.

    python scripts/check_experts.py --tasks Stack Door --episodes 20 --seed 0
    python scripts/check_experts.py --tasks libero_goal-3 --episodes 20 --first 20   # episodes 20..39

Episode i of a task uses env seed i and the expert generator `np.random.default_rng(seed * 1000 + i)`,
so a line of this report can be replayed exactly. The last line is JSON for scripts and CI.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from vla.data.collect import run_expert_episode
from vla.data.experts import EXPERTS
from vla.envs.config import env_config
from vla.envs.make import make_env


def check_task(task: str, episodes: int, seed: int, first: int = 0) -> dict:
    env = make_env(env_config({"task": task}))  # the kind that has the task
    results = []
    for i in range(first, first + episodes):
        success, episode = run_expert_episode(env, task, seed=i, expert_seed=seed * 1000 + i)
        results.append((success, len(episode)))
    env.close()
    lengths = [n for _, n in results]
    failed = [first + i for i, (ok, _) in enumerate(results) if not ok]
    return {
        "success": sum(ok for ok, _ in results),
        "episodes": episodes,
        "mean_len": round(float(np.mean(lengths)), 1),
        "max_len": int(max(lengths)),
        "cap": env.cfg.cap,  # the rollout cap in force (env.max_steps, else the task's)
        "failed_seeds": failed,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tasks", nargs="+", default=sorted(EXPERTS), help="default: all registered")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="expert rng of episode i: seed * 1000 + i")
    parser.add_argument("--first", type=int, default=0, help="the first episode's index i (env seed i)")
    args = parser.parse_args()

    report = {}
    for task in args.tasks:
        start = time.perf_counter()
        r = report[task] = check_task(task, args.episodes, args.seed, args.first)
        print(
            f"{task:18s} {r['success']:3d}/{r['episodes']:<3d} mean_len {r['mean_len']:6.1f} "
            f"max_len {r['max_len']:4d} (cap {r['cap']}) failed seeds {r['failed_seeds']} "
            f"[{time.perf_counter() - start:.0f} s]",
            flush=True,
        )
    print(json.dumps(report))


if __name__ == "__main__":
    main()
