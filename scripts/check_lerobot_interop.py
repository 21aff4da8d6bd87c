"""`make test-interop`: our LeRobotDataset export checked by real LeRobot code, a dataset written by
LeRobot's own API imported and trained on by us, and a LeRobot policy trained by LeRobot on our demos,
served to our evaluator and every strategy (issue #42). LeRobot runs in its own venv (`--lerobot-python`,
made by the Makefile: lerobot needs numpy 2), this script in ours.

    python scripts/check_lerobot_interop.py [--lerobot-python .venv-lerobot/bin/python] [--work DIR]
        [--part all|dataset|policy] [--demos 30] [--train-steps 300] [--episodes 10] [--num-envs 4]
        [--reuse-policy]

Datasets: our side writes a small dataset with a camera (smooth synthetic frames, 3 episodes) and its
reference arrays; tests/interop/lerobot_side.py loads it with LeRobotDataset (every frame, stats with
quantiles, a QUANTILES normalizer, delete_episodes, merge_datasets) and writes one of its own; we import
that one and take a training step on it.

Policy (`bring your own policy`): Lift demos from scripts/collect_demos.py, exported by
scripts/lerobot_dataset.py, rewritten by LeRobot's writer with the object state as
observation.environment_state (its diffusion policy needs an image or an environment state), trained by
`lerobot-train` (diffusion, CPU, a few hundred steps), served by scripts/serve_lerobot.py and evaluated
by scripts/evaluate.py remote=... under fixed (h = LeRobot's n_action_steps), ensembling and AAC on
seeded Lift episodes. Parity: the fixed strategy's first episodes, run again through our rollout runner
and recorded, give the same outcomes as evaluate.py's, and LeRobot's own select_action on the same
observations with the same noise gives the actions we executed (PARITY_ATOL). The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LEROBOT_OUTPUTS = ("deleted", "merged", "theirs", "ours_copy", "appended")  # what the LeRobot side writes
# LeRobot's select_action and our evaluator's executed actions, raw units: the same float32 computation on
# the same observations and noise (a DDIM diffusion policy, one row per call), so any difference is rounding
PARITY_ATOL = 1e-5
PARITY_EPISODES = 2
STRATEGIES = ("fixed", "ensemble", "aac")
# the diffusion policy lerobot-train fits on CPU in minutes: small U-Net, one observation step (the server
# keeps no history), DDIM (the chunk is a function of the initial noise), short warm-up for a short run
TRAIN_ARGS = (
    "--policy.type=diffusion",
    "--policy.device=cpu",
    "--policy.push_to_hub=false",
    "--policy.use_amp=false",
    "--policy.n_obs_steps=1",
    "--policy.horizon=16",
    "--policy.n_action_steps=8",
    "--policy.down_dims=[32,64,128]",
    "--policy.diffusion_step_embed_dim=32",
    "--policy.noise_scheduler_type=DDIM",
    "--policy.num_inference_steps=10",
    "--policy.optimizer_lr=1e-3",
    "--policy.scheduler_warmup_steps=20",
    "--batch_size=32",
    "--num_workers=0",
    "--eval_freq=0",
    "--log_freq=50",
    "--wandb.enable=false",
    "--seed=0",
)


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
    from dataclasses import replace

    import torch

    from vla.envs.features import canonical_name
    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    torch.manual_seed(0)
    episodes = [replace(e, obs={canonical_name(k): v for k, v in e.obs.items()}) for e in episodes]
    keys = [k for k in episodes[0].obs if not k.startswith("image.")]  # canonical state features (no cameras)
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


def run(command: list[str], what: str, log: Path | None = None, **kwargs) -> subprocess.CompletedProcess:
    """Run a step of the check, its output kept in `log` when given; on failure, the output's tail and a
    clear exit naming the step."""
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, **kwargs)
    if log is not None:
        from vla.utils.io import atomic_path

        log.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(log) as tmp:
            tmp.write_text(f"$ {' '.join(command)}\n{done.stdout}\n{done.stderr}")
    if done.returncode != 0:
        print(done.stdout[-4000:], done.stderr[-8000:], sep="\n", file=sys.stderr)
        raise SystemExit(f"{what} failed (exit {done.returncode}): {' '.join(command)[:300]}")
    return done


def last_json(done: subprocess.CompletedProcess) -> dict:
    return json.loads(done.stdout.strip().splitlines()[-1])


def quiet_env(**extra: str) -> dict:
    """One thread per process (the CPU is shared: torch's extra threads only contend), offline, headless."""
    return {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", **extra}


def lift_dataset(work: Path, demos: int) -> Path:
    """Lift demos collected by our expert, exported by us, rewritten by LeRobot's writer (`split`)."""
    hdf5 = work / "demos" / "Lift.hdf5"
    if not hdf5.exists():  # collection resumes from its shards when interrupted
        run(
            [
                sys.executable,
                "scripts/collect_demos.py",
                f"num_demos={demos}",
                f"out_path={hdf5}",
                "progress=false",
                f"hydra.run.dir={work / 'logs' / 'collect'}",
            ],
            "collecting Lift demos",
        )
    export = work / "lerobot" / "Lift"
    run(
        [sys.executable, "scripts/lerobot_dataset.py", "export", str(hdf5), str(export), "--overwrite"],
        "exporting the demos",
    )
    return export


def train_lerobot(args, work: Path, export: Path) -> Path:
    """lerobot-train on the split dataset; its last checkpoint's pretrained_model folder."""
    split, out = work / "lerobot" / "Lift_split", work / "lerobot_train"
    for folder in (split, out):  # LeRobot refuses to write into an existing folder
        shutil.rmtree(folder, ignore_errors=True)
    lerobot = Path(args.lerobot_python)
    run(
        [str(lerobot), "tests/interop/lerobot_policy_side.py", "split", str(export), str(split)],
        "LeRobot's rewrite of the export",
        env=quiet_env(),
    )
    train = lerobot.with_name("lerobot-train")
    run(
        [
            str(train),
            "--dataset.repo_id=vla/lift_split",
            f"--dataset.root={split}",
            f"--output_dir={out}",
            f"--steps={args.train_steps}",
            f"--save_freq={args.train_steps}",
            *TRAIN_ARGS,
        ],
        "lerobot-train",
        log=work / "logs" / "lerobot_train.log",
        env=quiet_env(),
    )
    return out / "checkpoints" / "last" / "pretrained_model"


class Served:
    """scripts/serve_lerobot.py in LeRobot's venv on a free port, until the block ends."""

    def __init__(self, lerobot_python: str, policy: Path, log: Path) -> None:
        self.log = log.open("w")
        command = [lerobot_python, "scripts/serve_lerobot.py", str(policy), "--port", "0"]
        self.process = subprocess.Popen(
            command, cwd=ROOT, stdout=subprocess.PIPE, stderr=self.log, text=True, env=quiet_env()
        )
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in self.process.stdout], daemon=True).start()
        deadline, found, line = time.monotonic() + 300, None, ""
        while found is None and time.monotonic() < deadline:
            try:
                line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            found = re.search(r"serving on (ws://\S+)", line)
        if found is None:
            self.close()
            raise SystemExit(f"serve_lerobot.py did not start (last line {line.strip()!r}); its log: {log}")
        self.url = found.group(1)

    def close(self) -> None:
        self.process.terminate()
        self.process.wait(30)
        self.log.close()


def evaluate_remote(url: str, work: Path, args, h: int) -> dict:
    """scripts/evaluate.py on the served policy: fixed (h), ensembling and AAC on seeded Lift episodes."""
    out = work / "evaluate"
    done = run(
        [
            sys.executable,
            "scripts/evaluate.py",
            f"remote={url}",
            f"strategy=[{','.join(STRATEGIES)}]",
            f"strategies.fixed.h={h}",
            f"num_episodes={args.episodes}",
            f"num_envs={args.num_envs}",
            "progress=false",
            f"output_dir={out}",
            "overwrite=true",
        ],
        "evaluate.py remote=",
        log=work / "logs" / "evaluate.log",
        env=quiet_env(),
    )
    metrics = json.loads((out / "metrics.json").read_text())
    from vla.eval.records import read_episodes_csv

    fixed = {
        r.seed: (r.success, r.length)
        for r in read_episodes_csv(out / "Lift" / "episodes.csv")
        if r.strategy == "fixed"
    }
    rows = {
        name: {
            "success": metrics[f"eval/Lift/{name}/success_rate"],
            "samples_per_episode": metrics[f"eval/Lift/{name}/samples_per_episode"],
            "ms_per_replan": metrics[f"eval/Lift/{name}/ms_per_inference"],
            "mean_chunk": metrics[f"eval/Lift/{name}/mean_chunk_size"],
        }
        for name in STRATEGIES
    }
    # evaluate logs its traffic (vla.utils.pylogger, on stderr): "[time][vla.evaluate][INFO] - remote ws://...: {...}"
    traffic = re.search(r"(?:^|\] - )remote \S+: (\{.*\})$", f"{done.stdout}\n{done.stderr}", re.MULTILINE)
    return {
        "strategies": rows,
        "fixed_episodes": fixed,
        "traffic": json.loads(traffic.group(1)) if traffic else {},
    }


def record_fixed(url: str, work: Path, h: int) -> tuple[Path, dict, dict]:
    """The fixed strategy's first PARITY_EPISODES episodes through our rollout runner (evaluate.py's
    engine) on the served policy, one env (one row a request, as one robot sends), every observation,
    executed action and replan seed recorded; the file, the outcomes and the wire's times."""
    from vla.deploy.remote import RemoteSampler
    from vla.envs import RobosuiteConfig
    from vla.envs.features import raw_key
    from vla.eval.rollout import RolloutRunner, episode_seeds
    from vla.inference.strategies import FixedChunk

    class RecordedFixed(FixedChunk):
        def start(self, num_envs: int) -> None:
            super().start(num_envs)
            self.log: list[tuple] = []
            self.seeds: dict[int, int] = {}

        def replan_seeds(self, envs: list[int]) -> list[int]:
            seeds = super().replan_seeds(envs)
            self.seeds.update(zip(envs, seeds, strict=True))
            return seeds

        def act(self, policy, obs, active, steps):
            self.seeds = {}
            actions = super().act(policy, obs, active, steps)
            for j, env in enumerate(active):
                row = {k: np.asarray(obs[k][j], np.float32) for k in policy.state_dims}
                self.log.append((self.episode[env], self.seeds.get(env, -1), row, actions[j]))
            return actions

    seeds = episode_seeds("Lift", PARITY_EPISODES, 0)
    runner = RolloutRunner(RobosuiteConfig(task="Lift"), num_envs=1)
    strategy = RecordedFixed(h=h, name="fixed")
    with RemoteSampler(url) as remote:
        try:
            results, _ = runner.run(remote, strategy, seeds)
        finally:
            runner.close()
        keys, traffic = list(remote.state_dims), remote.traffic.summary()
    log = strategy.log
    path = work / "parity.npz"
    np.savez(
        path,
        episode=np.array([e for e, *_ in log]),
        seed=np.array([s for _, s, *_ in log], np.int64),
        action=np.stack([a for *_, a in log]).astype(np.float32),
        # under the keys the LeRobot side knows (our export's, the simulator's raw keys)
        **{f"obs/{raw_key(k)}": np.stack([row[k] for _, _, row, _ in log]) for k in keys},
    )
    return path, {r.seed: (r.success, r.length) for r in results}, traffic


def trained_policy(args, work: Path) -> Path:
    """The policy folder: trained now, or (--reuse-policy) the one a previous run left in `work`."""
    folder = work / "lerobot_train" / "checkpoints" / "last" / "pretrained_model"
    if args.reuse_policy and (folder / "model.safetensors").is_file():
        return folder
    return train_lerobot(args, work, lift_dataset(work, args.demos))


def policy_check(args, work: Path) -> dict:
    """Train, serve and evaluate a LeRobot diffusion policy; the parity of the fixed strategy."""
    start = time.time()
    policy = trained_policy(args, work)
    trained = time.time()
    h = json.loads((policy / "config.json").read_text())["n_action_steps"]  # LeRobot executes this many
    served = Served(args.lerobot_python, policy, work / "serve_lerobot.log")
    try:
        evaluation = evaluate_remote(served.url, work, args, h)
        record, recorded, one_robot = record_fixed(served.url, work, h)
    finally:
        served.close()
    same = {s: evaluation["fixed_episodes"].get(s) for s in recorded}
    if same != recorded:
        raise SystemExit(f"the recorded fixed episodes {recorded} differ from evaluate.py's {same}")
    lerobot = Path(args.lerobot_python)
    parity = last_json(
        run(
            [str(lerobot), "tests/interop/lerobot_policy_side.py", "parity", str(policy), str(record)],
            "LeRobot's select_action parity",
            env=quiet_env(),
        )
    )
    if not parity["parity_max_abs_difference"] <= PARITY_ATOL:
        raise SystemExit(f"parity: {parity} exceeds {PARITY_ATOL}")
    print_policy_table(evaluation, args, parity, one_robot)
    return {
        "policy_strategies": evaluation["strategies"],
        "evaluate_traffic": evaluation["traffic"],
        "one_robot_traffic": one_robot,
        **parity,
        "parity_atol": PARITY_ATOL,
        "train_steps": args.train_steps,
        "train_seconds": round(trained - start, 1),
        "policy_seconds": round(time.time() - start, 1),
    }


def print_policy_table(evaluation: dict, args, parity: dict, one_robot: dict) -> None:
    print(
        f"LeRobot diffusion policy on Lift ({args.train_steps} lerobot-train steps), {args.episodes} seeded "
        f"episodes per strategy, {args.num_envs} envs, served over the wire:"
    )
    print("| strategy | success | samples/episode | mean chunk | ms per replan |")
    print("|---|---|---|---|---|")
    for name, row in evaluation["strategies"].items():
        print(
            f"| {name} | {row['success']:.0%} | {row['samples_per_episode']:.1f} | {row['mean_chunk']:.1f} "
            f"| {row['ms_per_replan']:.1f} |"
        )
    print(
        f"parity: fixed, {parity['parity_steps']} steps ({parity['parity_replans']} replans) of "
        f"{PARITY_EPISODES} episodes: max |ours - LeRobot select_action| = "
        f"{parity['parity_max_abs_difference']:.3g} (tolerance {PARITY_ATOL:g})",
        flush=True,
    )
    wire = evaluation["traffic"]
    if wire:
        print(
            f"evaluate.py: {wire['requests']} requests of {wire['rows'] / max(wire['requests'], 1):.1f} rows, "
            f"{wire['wire_ms_per_request']:.1f} ms each over the wire, {wire['server_ms_per_request']:.1f} ms "
            "of it sampling on the server (ms per replan: a request's time over the rows that replanned in it)"
        )
    print(
        f"one robot (1 row, 1 sample a request): {one_robot['wire_ms_per_request']:.1f} ms per replan over the "
        f"wire, {one_robot['server_ms_per_request']:.1f} ms of it sampling on the server",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--lerobot-python", default=str(ROOT / ".venv-lerobot" / "bin" / "python"))
    parser.add_argument("--work", default=None, help="where the datasets go (default: a temporary folder)")
    parser.add_argument("--part", choices=("all", "dataset", "policy"), default="all")
    parser.add_argument("--demos", type=int, default=30, help="Lift demos the LeRobot policy trains on")
    parser.add_argument("--train-steps", type=int, default=300, help="lerobot-train steps (CPU)")
    parser.add_argument("--episodes", type=int, default=10, help="seeded Lift episodes per strategy")
    parser.add_argument("--num-envs", type=int, default=4, help="envs evaluate.py steps together")
    parser.add_argument(
        "--reuse-policy",
        action="store_true",
        help="serve the policy a previous run left in --work (no training)",
    )
    args = parser.parse_args()
    if not Path(args.lerobot_python).exists():
        raise SystemExit(f"no {args.lerobot_python}: `make test-interop` creates LeRobot's venv first")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        work.mkdir(parents=True, exist_ok=True)
        result = dataset_check(args, work) if args.part in ("all", "dataset") else {}
        if args.part in ("all", "policy"):
            result |= policy_check(args, work)
    print(json.dumps(result))


def dataset_check(args, work: Path) -> dict:
    """Our export read, edited and written by LeRobot's dataset code; its dataset imported and trained on."""
    import pyarrow.parquet as pq

    from vla.data.lerobot_export import export_lerobot
    from vla.data.lerobot_import import import_lerobot

    start = time.time()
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
    side = [
        args.lerobot_python,
        str(ROOT / "tests/interop/lerobot_side.py"),
        str(ours),
        str(work / "reference.npz"),
    ]
    lerobot = last_json(run([*side, str(work)], "the LeRobot side"))
    back, env_args = import_lerobot(theirs)
    assert len(back) == 2 and all(len(e.actions) == 10 for e in back), [len(e.actions) for e in back]
    loss = train_one_step(back)
    return {
        **lerobot,
        "imported_theirs": len(back),
        "theirs_env_args": env_args,
        "one_step_loss": round(loss, 4),
        "seconds": round(time.time() - start, 1),
    }


if __name__ == "__main__":
    main()
