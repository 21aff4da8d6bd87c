"""The LeRobot side of `make test-interop`'s policy check (issue #42), run by the pinned lerobot in its own
venv (.venv-lerobot). Two commands, each printing one JSON line of what it did:

    split  <our export> <out>     our LeRobotDataset export, read by LeRobotDataset and written again by
                                  LeRobot's own writer with the object state as observation.environment_state
    parity <policy> <record.npz>  LeRobot's own select_action on the observations our evaluator saw, each
                                  replan seeded as ours was; the largest difference from the actions we executed

`split` exists because LeRobot's diffusion (and ACT) policies refuse inputs without an image or an
environment state; the robot's own keys stay observation.state. Feature names keep our exporter's
`<key>.<i>`, so scripts/serve_lerobot.py maps our observation keys onto both features from the metadata.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
ENV_STATE_KEYS = ("object-state",)  # our keys that LeRobot reads as the environment's state


def key_of(name: str) -> str:
    """`robot0_eef_pos.2` -> `robot0_eef_pos`: which of our observation keys a state column came from."""
    return name.rsplit(".", 1)[0]


def split(ours: Path, out: Path) -> dict:
    """Our export rewritten by LeRobot's writer: observation.state (the robot) and
    observation.environment_state (ENV_STATE_KEYS), the actions and the task, episode by episode."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("vla/lift", root=ours)
    names = ds.meta.features["observation.state"]["names"]
    env = [i for i, n in enumerate(names) if key_of(n) in ENV_STATE_KEYS]
    robot = [i for i, n in enumerate(names) if key_of(n) not in ENV_STATE_KEYS]
    if not env or not robot:
        raise SystemExit(f"{ours}: observation.state names {names} hold no {ENV_STATE_KEYS} or nothing else")

    def feature(columns: list[int]) -> dict:
        return {"dtype": "float32", "shape": (len(columns),), "names": [names[i] for i in columns]}

    action = ds.meta.features["action"]
    features = {
        "observation.state": feature(robot),
        "observation.environment_state": feature(env),
        "action": {"dtype": "float32", "shape": tuple(action["shape"]), "names": action["names"]},
    }
    new = LeRobotDataset.create("vla/lift_split", fps=ds.fps, features=features, root=out, use_videos=False)
    data = ds.hf_dataset.with_format("numpy")
    state, actions = np.asarray(data["observation.state"]), np.asarray(data["action"])
    episodes, tasks = np.asarray(data["episode_index"]), np.asarray(data["task_index"])
    for episode in np.unique(episodes):
        for i in np.flatnonzero(episodes == episode):
            new.add_frame(
                {
                    "observation.state": state[i, robot].astype(np.float32),
                    "observation.environment_state": state[i, env].astype(np.float32),
                    "action": actions[i].astype(np.float32),
                    "task": ds.meta.tasks.index[int(tasks[i])],
                }
            )
        new.save_episode()
    new.finalize()
    return {
        "episodes": int(new.num_episodes),
        "frames": int(new.num_frames),
        "state": len(robot),
        "env": len(env),
    }


def load(policy_dir: Path):
    """A LeRobot policy folder as LeRobot runs it: the policy and its saved pre- and post-processors."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    config = PreTrainedConfig.from_pretrained(policy_dir)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(policy_dir, config=config).eval()
    pre, post = make_pre_post_processors(config, pretrained_path=str(policy_dir))
    return policy, pre, post


def feature_map(policy_dir: Path, policy):
    """How the server maps our observation keys onto the policy's inputs (scripts/serve_lerobot.py), so
    LeRobot sees exactly the observations our evaluator sent."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("serve_lerobot", ROOT / "scripts" / "serve_lerobot.py")
    serve = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(serve)
    info = json.loads((serve.dataset_root(policy_dir, None) / "meta" / "info.json").read_text())
    inputs = {k: tuple(f.shape) for k, f in policy.config.input_features.items()}
    return serve.FeatureMap(info, inputs, language=False, source=str(policy_dir))


def parity(policy_dir: Path, record: Path) -> dict:
    """Replay each recorded episode through LeRobot's select_action: seeded as our replan was at each
    step where we replanned (and LeRobot's queue must be empty exactly there), every action compared."""
    policy, pre, post = load(policy_dir)
    features = feature_map(policy_dir, policy)
    data = np.load(record)
    keys = list(features.state_dims)
    worst, steps, replans = 0.0, 0, 0
    for episode in np.unique(data["episode"]):
        rows = data["episode"] == episode
        seeds, ours = data["seed"][rows], data["action"][rows]
        observed = {k: data[f"obs/{k}"][rows] for k in keys}
        policy.reset()
        for t in range(len(ours)):
            empty = len(policy._queues["action"]) == 0  # select_action replans now
            if empty != (seeds[t] >= 0):
                raise SystemExit(f"episode {episode} step {t}: LeRobot replans={empty}, ours={seeds[t] >= 0}")
            if empty:
                torch.manual_seed(int(seeds[t]))  # the noise our server drew from this replan's seed
                replans += 1
            batch = pre(features.batch({k: v[t : t + 1] for k, v in observed.items()}))
            action = post(policy.select_action(batch))[0].numpy()
            worst = max(worst, float(np.abs(action - ours[t]).max()))
            steps += 1
    return {"parity_steps": steps, "parity_replans": replans, "parity_max_abs_difference": worst}


def main() -> None:
    start = time.time()
    command, args = sys.argv[1], [Path(a) for a in sys.argv[2:]]
    out = split(*args) if command == "split" else parity(*args) if command == "parity" else None
    if out is None:
        raise SystemExit(f"unknown command {command!r}: split or parity")
    import lerobot

    print(json.dumps({"lerobot": lerobot.__version__, **out, "seconds": round(time.time() - start, 1)}))


if __name__ == "__main__":
    main()
