"""A robosuite "robot" driven through a policy server at a fixed control rate, the way a real robot
would be (start the server first: python scripts/serve.py ckpt_path=... port=8000):

    python scripts/robot_client.py --task Lift --episodes 5 --hz 20 [--port 8000] [--api-key KEY]

Inference runs in a background thread while the queue executes (vla.deploy.runner); the delay each
replan saw is measured in control steps and sent back to the server. Prints one line per episode and a
JSON summary last.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from vla.deploy.runner import AsyncRunner, bounds_from_metadata
from vla.envs.config import env_config
from vla.envs.initial_states import episode_seeds
from vla.envs.make import make_env


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="Lift")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--hz", type=float, default=20.0, help="control rate; 0: as fast as the sim steps")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--api-key", default=None)
    parser.add_argument("--max-steps", type=int, default=None, help="rollout cap (default: the task's)")
    parser.add_argument("--horizon", type=int, default=None, help=argparse.SUPPRESS)  # renamed: refused
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.horizon is not None:
        parser.error("--horizon is now --max-steps (the rollout cap; horizon is the chunk length)")

    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    client = WebsocketClientPolicy(host=args.host, port=args.port, api_key=args.api_key)
    meta = client.get_server_metadata()
    env = make_env(env_config({"task": args.task, "max_steps": args.max_steps}))  # the task's kind
    runner = AsyncRunner(
        client.infer, list(meta["state_keys"]), args.hz, action_bounds=bounds_from_metadata(meta)
    )
    logs = []
    for seed in episode_seeds(args.task, args.episodes, args.seed):
        log = runner.run_episode(env, seed, env.cfg.cap)
        logs.append(log)
        print(
            f"seed {seed}: {'success' if log.success else 'failure'} in {log.steps} steps, "
            f"{len(log.replans)} replans, delays {sorted(set(log.delays))} steps"
        )
    env.close()
    delays = [d for log in logs for d in log.delays[1:]]
    print(
        json.dumps(
            {
                "task": args.task,
                "episodes": len(logs),
                "success_rate": float(np.mean([log.success for log in logs])),
                "control_hz": args.hz,
                "mean_delay_steps": float(np.mean(delays)) if delays else 0.0,
                "starved_steps": int(sum(r.starved for log in logs for r in log.replans)),
                "strategy": meta.get("strategy"),
            }
        )
    )


if __name__ == "__main__":
    main()
