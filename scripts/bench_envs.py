"""Env steps per second: without and with cameras, in this process and with 2 worker processes.

    python scripts/bench_envs.py [--task Lift] [--steps 200] [--image-size 84]

Random actions (the arm wanders, as a policy's would); the last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from vla.envs.config import EnvConfig, env_config
from vla.envs.vector import make_envs


def steps_per_second(cfg: EnvConfig, num_envs: int, subprocess: bool, steps: int) -> float:
    envs = make_envs(cfg, num_envs, subprocess=subprocess)
    try:
        for i in range(num_envs):
            envs.reset(i, i)
        rng = np.random.default_rng(0)
        indices = list(range(num_envs))
        envs.step(indices, rng.uniform(-1, 1, (num_envs, 7)))  # warm-up
        start = time.perf_counter()
        for _ in range(steps):
            for i, (_, _, done, _) in zip(
                indices, envs.step(indices, rng.uniform(-1, 1, (num_envs, 7)) * 0.3), strict=True
            ):
                if done:
                    envs.reset(i, int(rng.integers(1 << 30)))
        return steps * num_envs / (time.perf_counter() - start)
    finally:
        envs.close()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="Lift")
    parser.add_argument("--steps", type=int, default=200, help="steps per env")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--cameras", default="agentview,robot0_eye_in_hand")
    args = parser.parse_args()
    rows = []
    for label, cameras in (
        ("no cameras", []),
        (f"{args.cameras} @ {args.image_size}px", args.cameras.split(",")),
    ):
        cfg = env_config(
            {"task": args.task, "cameras": cameras, "image_size": args.image_size, "max_steps": 10_000}
        )
        for workers in (1, 2):
            sps = steps_per_second(cfg, workers, subprocess=workers > 1, steps=args.steps)
            rows.append({"obs": label, "workers": workers, "steps_per_s": round(sps, 1)})
            print(f"{args.task:<12} {label:<40} workers={workers}  {sps:8.1f} steps/s", flush=True)
    print(json.dumps({"task": args.task, "rows": rows}))


if __name__ == "__main__":
    main()
