"""Where a LIBERO episode's time goes, and episodes per core-hour: env resets, steps, replans, the rest.

    python scripts/bench_rollouts.py [--task libero_goal-3] [--episodes 6] [--h 16] [--compare-sim-reuse]
                                     [--ckpt PATH]

One env in this process, one torch thread (one job per core), a random-weights policy of the suite's
recipe (configs/experiment/<suite>.yaml: MiniLM instruction tokens, low-dim state, the MLP flow head),
fixed chunks of h, on the task's first official initial states; or a trained policy with --ckpt. A random
policy runs every episode to the cap, so the table gives seconds per reset and per step as well as per
episode. With --compare-sim-reuse
the same block runs first with robosuite's own resets, then through vla.envs.sim_reuse, and the episodes
are checked to end the same (success and length; tests/envs/test_sim_reuse.py checks every state). The last line is JSON.
"""

from __future__ import annotations

import argparse
import json

import torch


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="libero_goal-3")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--h", type=int, default=16, help="fixed chunk size")
    parser.add_argument("--compare-sim-reuse", action="store_true")
    parser.add_argument(
        "--ckpt", default=None, help="a trained policy (.ckpt, pretrained dir or hub id) instead"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)

    import vla.envs.sim_reuse as sim_reuse
    from vla.envs.libero_tasks import official_seed
    from vla.eval.bench import bench_policy
    from vla.eval.pace import time_block
    from vla.inference.strategies import FixedChunk

    suite = args.task.rsplit("-", 1)[0]
    policy, _, what = bench_policy(
        "flow_mlp", [f"experiment={suite}", f"env.task={args.task}"], ckpt=args.ckpt
    )
    env_cfg = policy_env_config(suite, args.task)
    seeds = [official_seed(i) for i in range(args.episodes)]
    runs = {}
    if args.compare_sim_reuse:
        with sim_reuse.disabled():
            runs["robosuite's resets"] = time_block(env_cfg, policy, FixedChunk(h=args.h), seeds)
    runs["sim_reuse"] = time_block(env_cfg, policy, FixedChunk(h=args.h), seeds)
    print(f"{args.task}, {what}, fixed h={args.h}, {args.episodes} official starts, 1 env, 1 torch thread")
    print(
        "| resets | s/episode | reset (s) | steps (s) | ms/step | replans (s) | other (s) | episodes/core-hour |"
    )
    print("|---|---|---|---|---|---|---|---|")
    rows = {}
    for name, pace in runs.items():
        part = pace.per_episode
        ms_step = 1000 * pace.seconds["step"] / pace.calls["step"]
        print(
            f"| {name} | {pace.wall_s / pace.episodes:.2f} | {part['reset']:.2f} | {part['step']:.2f} | "
            f"{ms_step:.1f} | {part['replan']:.2f} | {part['other']:.2f} | {pace.episodes_per_core_hour:.0f} |"
        )
        rows[name] = {
            "s_per_episode": round(pace.wall_s / pace.episodes, 3),
            **{f"{k}_s": round(v, 3) for k, v in part.items()},
            "ms_per_step": round(ms_step, 2),
            "steps": pace.steps,
            "successes": pace.successes,
            "episodes_per_core_hour": round(pace.episodes_per_core_hour, 1),
            "build_s": round(pace.build_s, 2),
        }
    outcomes = {tuple(p.outcomes) for p in runs.values()}
    if len(runs) > 1:
        print("the same episodes (success, length) both ways:", "yes" if len(outcomes) == 1 else "NO")
    print(json.dumps({"task": args.task, "episodes": args.episodes, "h": args.h, "runs": rows}))


def policy_env_config(suite: str, task: str):
    from hydra import compose, initialize_config_dir

    from vla.envs.config import env_config
    from vla.utils.cli import CONFIG_DIR
    from vla.utils.config import to_plain

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"experiment={suite}", f"env.task={task}"])
    return env_config(to_plain(cfg.env), "env")


if __name__ == "__main__":
    main()
