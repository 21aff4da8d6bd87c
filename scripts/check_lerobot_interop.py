"""`make test-interop`: our LeRobotDataset export checked by real LeRobot code, and a dataset written by
LeRobot's own API imported and trained on by us. LeRobot runs in its own venv (`--lerobot-python`, made by
the Makefile: lerobot needs numpy 2), this script in ours.

    python scripts/check_lerobot_interop.py [--lerobot-python .venv-lerobot/bin/python] [--work DIR]

Our side writes a small dataset with a camera (smooth synthetic frames, 3 episodes) and its reference
arrays; tests/interop/lerobot_side.py loads it with LeRobotDataset (every frame, stats with quantiles, a
QUANTILES normalizer, delete_episodes, merge_datasets) and writes one of its own; we import that one and
take a training step on it. The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LEROBOT_OUTPUTS = ("deleted", "merged", "theirs", "ours_copy", "appended")  # what the LeRobot side writes


def synthetic_episodes(n: int = 3):
    """Episodes with state, actions, a MuJoCo-like state and a 32 px camera of smooth moving ramps."""
    from vla.data.hdf5 import Episode

    rng = np.random.default_rng(0)
    ramp = np.linspace(0, 255, 32, dtype=np.float32)
    out = []
    for e in range(n):
        t = 12 + 3 * e
        frames = [
            np.stack(
                [
                    np.tile(np.clip(0.5 * ramp + 4 * i, 0, 255)[None, :], (32, 1)),
                    np.tile(ramp[:, None], (1, 32)),
                    np.full((32, 32), 60.0 * e),
                ],
                -1,
            )
            for i in range(t)
        ]
        obs = {
            "robot0_eef_pos": rng.normal(size=(t, 3)).astype(np.float32),
            "object-state": rng.normal(size=(t, 5)).astype(np.float32),
            "agentview_image": np.clip(np.stack(frames), 0, 255).astype(np.uint8),
        }
        dones = np.zeros(t, np.int64)
        dones[-1] = 1
        actions = rng.uniform(-1, 1, size=(t, 7)).astype(np.float32)
        out.append(
            Episode(
                obs,
                actions,
                np.zeros(t),
                dones,
                rng.normal(size=(t, 9)),
                {"instruction": "lift the red cube"},
            )
        )
    return out


def train_one_step(episodes) -> float:
    """One optimizer step of the MLP flow head on the imported episodes: the data is usable as training data."""
    import torch

    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    keys = [k for k in episodes[0].obs if not k.endswith("_image")]
    dims = {k: int(episodes[0].obs[k].shape[1]) for k in keys}
    horizon = 4
    policy = FlowPolicy(
        PolicyConfig(state_keys=keys, horizon=horizon, head=MLPHeadConfig(hidden_dim=32)), DataSpec(dims, 7)
    )
    states = torch.cat([torch.as_tensor(np.concatenate([e.obs[k] for e in episodes])) for k in keys], -1)
    actions = torch.as_tensor(np.concatenate([e.actions for e in episodes]))
    policy.fit_normalizers(states, actions)
    starts = [(e, t) for e in episodes for t in range(len(e.actions) - horizon)]
    batch = {
        "obs": {k: torch.as_tensor(np.stack([e.obs[k][t] for e, t in starts])) for k in keys},
        "actions": torch.as_tensor(np.stack([e.actions[t : t + horizon] for e, t in starts])),
    }
    optimizer = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-3)
    loss = policy.compute_loss(batch)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--lerobot-python", default=str(ROOT / ".venv-lerobot" / "bin" / "python"))
    parser.add_argument("--work", default=None, help="where the datasets go (default: a temporary folder)")
    args = parser.parse_args()
    if not Path(args.lerobot_python).exists():
        raise SystemExit(f"no {args.lerobot_python}: `make test-interop` creates LeRobot's venv first")
    import pyarrow.parquet as pq

    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot

    start = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        work.mkdir(parents=True, exist_ok=True)
        episodes = synthetic_episodes()
        ours = export_lerobot(episodes, work / "ours", task="lift the red cube", overwrite=True)
        data = pq.read_table(sorted((ours / "data").rglob("*.parquet"))).to_pydict()
        order = np.argsort(data["index"])
        np.savez(
            work / "reference.npz",
            state=np.asarray(data["observation.state"], np.float32)[order],
            action=np.asarray(data["action"], np.float32)[order],
            frames=np.concatenate([e.obs["agentview_image"] for e in episodes]),
        )
        theirs = work / "theirs"
        for folder in LEROBOT_OUTPUTS:  # LeRobot refuses to write into an existing folder
            if (work / folder).exists():
                shutil.rmtree(work / folder)
        run = subprocess.run(
            [
                args.lerobot_python,
                str(ROOT / "tests/interop/lerobot_side.py"),
                str(ours),
                str(work / "reference.npz"),
                str(work),
            ],
            capture_output=True,
            text=True,
        )
        if run.returncode != 0:
            print(run.stdout[-4000:], run.stderr[-8000:], sep="\n", file=sys.stderr)
            raise SystemExit(f"the LeRobot side failed (exit {run.returncode})")
        lerobot = json.loads(run.stdout.strip().splitlines()[-1])
        back, env_args = import_lerobot(theirs)
        assert len(back) == 2 and all(len(e.actions) == 10 for e in back), [len(e.actions) for e in back]
        loss = train_one_step(back)
        result = {
            **lerobot,
            "imported_theirs": len(back),
            "theirs_env_args": env_args,
            "one_step_loss": round(loss, 4),
            "seconds": round(time.time() - start, 1),
        }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
