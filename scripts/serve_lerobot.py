"""Serve a LeRobot policy as a chunk sampler (mode sample), so that every strategy and scripts/evaluate.py
run on it: `python scripts/evaluate.py remote=ws://127.0.0.1:8000 strategy=[fixed,ensemble,aac]`.

    .venv-lerobot/bin/python scripts/serve_lerobot.py <policy dir> [--dataset DIR] [--port 8000]
        [--host 127.0.0.1] [--api-key-env VLA_API_KEY] [--device cpu] [--torch-threads 1]

It runs in LeRobot's own venv (`make .venv-lerobot/.installed`) and serves with our server from this
checkout (vla.deploy: sessions, batching, the api key, rate limits, the inference deadline, and every chunk
checked finite and inside the announced bounds before it leaves), which needs torch, numpy, msgpack and
websockets only. The policy folder is loaded with LeRobot's `from_pretrained` and its saved pre- and
post-processors (normalization).

Our observation keys map onto the policy's input features through the metadata of the dataset it was
trained on (`--dataset`, default: the `dataset.root` of its train_config.json): a state feature's column
names are `<key>.<i>` (our exporter, vla.data.lerobot), so `observation.state` and
`observation.environment_state` are our keys concatenated in that order; `observation.images.<cam>` is our
`<cam>_image` (uint8 [H, W, 3]); `task` is the instruction, for a policy that tokenizes one.

N chunks per row are N noise draws from the row's seed (`torch.Generator().manual_seed(seed)`):

- diffusion: LeRobot's `DiffusionModel.conditional_sample`. With DDPM each row is sampled with the row's
  generator (its initial noise and each step's noise); with DDIM (eta 0, no noise after the first) all
  rows go in one call with that initial noise. With N = 1 that is the noise LeRobot's own `select_action`
  draws after `torch.manual_seed(seed)`. The chunk is the whole predicted horizon from the current
  observation; LeRobot itself executes its first `n_action_steps` (in the metadata). The inference
  deadline is checked between calls.
- flow matching (smolvla, pi0, pi05): `predict_action_chunk(batch, noise=[N, chunk_size, max_action_dim])`.
- ACT: deterministic at inference; the N samples of a row are one chunk repeated, and the metadata says
  so (`sampler.deterministic`), so the evaluator warns that AAC's entropy and BID have nothing to read.

Refused, with the reason: other policy types, and policies that read an observation history
(`n_obs_steps` > 1: the server keeps none across requests).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # LeRobot's venv does not install vla: its server comes from this checkout
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from vla.policy import ACTION_MARGIN, ChunkSamples, InferenceDeadline  # noqa: E402

IMAGES = "observation.images."
CAMERA_SUFFIX = "_image"  # our camera keys (vla.data.lerobot names the feature without it)
STATE_FEATURES = ("observation.state", "observation.environment_state")
FLOW_MATCHING = ("smolvla", "pi0", "pi05")  # their predict_action_chunk takes the initial noise
DETERMINISTIC = ("act",)  # one chunk per observation at inference
MIN_HALF_WIDTH = 1e-6  # a constant action dim gets half-width 1, as vla.models.normalizer does


class ServeError(ValueError):
    """A policy folder or dataset this server cannot serve; the message says which and why."""


def state_columns(feature: str, names: Sequence | None, source: str) -> dict[str, int]:
    """{our key: width} that a state feature concatenates, in order, from its column names `<key>.<i>`."""
    keys: dict[str, int] = {}
    for name in names or []:
        key, _, index = str(name).rpartition(".")
        if not key or not index.isdigit():
            raise ServeError(f"{source}: {feature} column {name!r} is not `<observation key>.<index>`")
        if (key in keys and next(reversed(keys)) != key) or int(index) != keys.get(key, 0):
            raise ServeError(f"{source}: {feature} columns of {key!r} are not contiguous 0, 1, ... ({names})")
        keys[key] = keys.get(key, 0) + 1
    if not keys:
        raise ServeError(f"{source}: {feature} has no column names, so no observation key maps onto it")
    return keys


class FeatureMap:
    """How our observation rows become the policy's input features (module docstring)."""

    def __init__(
        self, info: Mapping, inputs: Mapping[str, Sequence[int]], language: bool, source: str
    ) -> None:
        features = info.get("features") or {}
        self.states: dict[str, dict[str, int]] = {}
        self.cameras: dict[str, str] = {}
        for feature, shape in inputs.items():
            if feature.startswith(IMAGES):
                self.cameras[feature] = feature.removeprefix(IMAGES) + CAMERA_SUFFIX
            elif feature in STATE_FEATURES:
                if feature not in features:
                    raise ServeError(f"{source}: the policy reads {feature}, which the dataset lacks")
                columns = state_columns(feature, features[feature].get("names"), source)
                if sum(columns.values()) != int(shape[0]):
                    raise ServeError(
                        f"{source}: {feature} has {sum(columns.values())} columns, the policy reads {shape[0]}"
                    )
                self.states[feature] = columns
            else:
                raise ServeError(f"{source}: no observation key maps onto the policy's input {feature!r}")
        self.language = language
        self.state_dims: dict[str, int] = {}
        for columns in self.states.values():
            for key, width in columns.items():
                if self.state_dims.setdefault(key, width) != width:
                    raise ServeError(
                        f"{source}: {key!r} is {width} wide in one feature, {self.state_dims[key]} in another"
                    )

    @property
    def observation_keys(self) -> list[str]:
        return [*self.state_dims, *self.cameras.values(), *(["instruction"] if self.language else [])]

    def batch(self, obs: Mapping) -> dict:
        """The policy's raw inputs for B rows: float32 states, images float [B, 3, H, W] in [0, 1], task."""
        out: dict = {
            feature: torch.as_tensor(
                np.concatenate([np.asarray(obs[k], np.float32) for k in columns], axis=1)
            )
            for feature, columns in self.states.items()
        }
        for feature, key in self.cameras.items():
            out[feature] = torch.as_tensor(np.asarray(obs[key])).permute(0, 3, 1, 2).float() / 255.0
        if self.language:
            out["task"] = [str(text) for text in obs["instruction"]]
        return out


def action_bounds(stats: Mapping, margin: float = ACTION_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """The dataset's action range widened by `margin` of its half-width at each end (vla.policy.ACTION_MARGIN,
    as our own policies announce); a constant dim gets half-width 1, as our normalizer gives it."""
    low, high = (np.asarray(stats["action"][k], np.float64) for k in ("min", "max"))
    centre, half = (high + low) / 2, (high - low) / 2
    half = np.where(half < MIN_HALF_WIDTH, 1.0, half) * (1.0 + margin)
    return (centre - half).astype(np.float32), (centre + half).astype(np.float32)


def row_noise(seed: int, shape: tuple[int, ...]) -> torch.Tensor:
    """A row's initial noise: the first draws of its seed's generator (what torch.manual_seed(seed) and a
    randn of that shape give)."""
    return torch.randn(shape, generator=torch.Generator().manual_seed(int(seed)))


class LeRobotSampler:
    """A LeRobot policy as a chunk sampler (vla.inference.sampler) our server serves in mode sample."""

    supports_noise = False  # not over the wire: the server draws the noise from the seeds
    supports_inpainting = False
    normalized_output = True  # the policy's output before its post-processor (unnormalization)

    def __init__(self, policy, preprocess, postprocess, features: FeatureMap, bounds, name: str) -> None:
        config = policy.config
        self.kind = str(config.type)
        if self.kind not in ("diffusion", *FLOW_MATCHING, *DETERMINISTIC):
            raise ServeError(
                f"{name}: policy type {self.kind!r} is not served here (diffusion, {', '.join(FLOW_MATCHING)}, "
                f"{', '.join(DETERMINISTIC)}): its N samples per observation are not defined"
            )
        if int(getattr(config, "n_obs_steps", 1)) != 1:
            raise ServeError(
                f"{name}: n_obs_steps={config.n_obs_steps}: the policy reads an observation history, which "
                "a sample request does not carry; serve one trained with n_obs_steps=1"
            )
        self.policy, self.preprocess, self.postprocess = policy, preprocess, postprocess
        self.features, self.bounds, self.name = features, bounds, name
        self.deterministic = self.kind in DETERMINISTIC
        self.action_dim = int(config.output_features["action"].shape[0])
        self.horizon = int(config.horizon if self.kind == "diffusion" else config.chunk_size)
        self.n_action_steps = int(config.n_action_steps)
        self.state_dims = dict(features.state_dims)
        self.observation_keys = features.observation_keys
        self.device = torch.device(getattr(config, "device", None) or "cpu")
        self.ddim = getattr(config, "noise_scheduler_type", None) == "DDIM"  # eta 0: no noise after the first

    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bounds

    @torch.no_grad()
    def sample_chunks(
        self, obs: Mapping, num_samples: int = 1, *, seeds: Sequence[int], deadline=None
    ) -> ChunkSamples:
        """normalized and raw [B, N, H, D], row b's N chunks drawn from seeds[b] alone."""
        batch = self.preprocess(self.features.batch(obs))
        rows = len(seeds)
        if self.kind == "diffusion":
            normalized = self._diffusion(batch, num_samples, seeds, deadline)
        elif self.deterministic:
            normalized = self.policy.predict_action_chunk(batch)[:, None].expand(-1, num_samples, -1, -1)
        else:
            normalized = self._flow(batch, num_samples, seeds, deadline)
        normalized = normalized[:, :, : self.horizon, : self.action_dim].float().cpu()
        flat = normalized.reshape(-1, self.action_dim)
        raw = torch.as_tensor(self.postprocess(flat.clone())).reshape(rows, num_samples, self.horizon, -1)
        return ChunkSamples(normalized.contiguous(), raw.float())

    def _diffusion(self, batch: dict, num_samples: int, seeds: Sequence[int], deadline) -> torch.Tensor:
        model = self.policy.diffusion
        inputs = {k: v.unsqueeze(1) for k, v in batch.items() if k in STATE_FEATURES}  # one observation step
        if self.features.cameras:  # [B, 1, cameras, C, H, W], as select_action stacks them
            inputs["observation.images"] = torch.stack([batch[k] for k in self.features.cameras], dim=-4)[
                :, None
            ]
        cond = model._prepare_global_conditioning(inputs)
        check_deadline(deadline, 0)
        if self.ddim:  # the chunk is a function of the initial noise: every row in one call
            shape = (num_samples, self.horizon, self.action_dim)
            noise = torch.cat([row_noise(seed, shape) for seed in seeds]).to(self.device)
            out = model.conditional_sample(
                len(seeds) * num_samples, cond.repeat_interleave(num_samples, 0), noise=noise
            )
            return out.reshape(len(seeds), num_samples, *out.shape[1:])
        out = []
        for b, seed in enumerate(seeds):  # DDPM draws each step's noise too: from the row's generator
            check_deadline(deadline, b)
            generator = torch.Generator(device=self.device).manual_seed(int(seed))
            out.append(
                model.conditional_sample(num_samples, cond[b : b + 1].expand(num_samples, -1), generator)
            )
        return torch.stack(out)

    def _flow(self, batch: dict, num_samples: int, seeds: Sequence[int], deadline) -> torch.Tensor:
        shape = (num_samples, int(self.policy.config.chunk_size), int(self.policy.config.max_action_dim))
        out = []
        for b, seed in enumerate(seeds):
            check_deadline(deadline, b)
            row = {k: repeat_row(v, b, num_samples) for k, v in batch.items()}
            noise = row_noise(seed, shape).to(self.device)
            self.policy.reset()  # its queues hold the previous call's rows
            out.append(self.policy.predict_action_chunk(row, noise=noise))
        return torch.stack(out)


def repeat_row(value, row: int, times: int):
    """Row `row` of a batched input, `times` times (tensors and lists, such as tokenized tasks)."""
    if isinstance(value, torch.Tensor) and value.dim() > 0:
        return value[row : row + 1].expand(times, *value.shape[1:])
    return [value[row]] * times if isinstance(value, list) else value


def check_deadline(deadline: float | None, row: int) -> None:
    if deadline is not None and time.monotonic() > deadline:
        raise InferenceDeadline(f"sampling ran past its deadline before row {row}: stopped, no chunk")


def fingerprint(policy_dir: Path) -> str:
    """What names the weights and their config (an evaluation's resume key): sha256 of the folder's files."""
    digest = hashlib.sha256()
    for path in sorted(p for p in policy_dir.iterdir() if p.is_file()):
        digest.update(path.name.encode())
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()[:16]


def dataset_root(policy_dir: Path, dataset: str | None) -> Path:
    """--dataset, or the dataset.root its train_config.json names; a folder with meta/info.json."""
    if dataset is None:
        train = policy_dir / "train_config.json"
        try:
            dataset = json.loads(train.read_text())["dataset"]["root"]
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ServeError(
                f"{train}: no dataset.root ({err}); pass --dataset <LeRobot dataset folder>"
            ) from None
    root = Path(dataset)
    if not (root / "meta" / "info.json").is_file() or not (root / "meta" / "stats.json").is_file():
        raise ServeError(f"--dataset {root}: no meta/info.json and meta/stats.json (a LeRobotDataset folder)")
    return root


def load(
    policy_dir: str | Path, dataset: str | None = None, device: str = "cpu"
) -> tuple[LeRobotSampler, dict]:
    """The policy folder as a sampler, and the metadata the server announces beside its own."""
    import lerobot
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    policy_dir = Path(policy_dir)
    if not (policy_dir / "config.json").is_file():
        raise ServeError(f"{policy_dir}: no config.json (a LeRobot policy folder, e.g. .../pretrained_model)")
    root = dataset_root(policy_dir, dataset)
    config = PreTrainedConfig.from_pretrained(policy_dir)
    config.device = device
    policy = get_policy_class(config.type).from_pretrained(policy_dir, config=config).eval()
    preprocess, postprocess = make_pre_post_processors(config, pretrained_path=str(policy_dir))
    language = any("token" in type(step).__name__.lower() for step in preprocess.steps)
    info = json.loads((root / "meta" / "info.json").read_text())
    inputs = {k: tuple(f.shape) for k, f in config.input_features.items()}
    features = FeatureMap(info, inputs, language, str(root))
    bounds = action_bounds(json.loads((root / "meta" / "stats.json").read_text()))
    sampler = LeRobotSampler(policy, preprocess, postprocess, features, bounds, str(policy_dir))
    metadata = {
        "policy": {"name": policy_dir.name, "type": sampler.kind, "fingerprint": fingerprint(policy_dir)},
        "lerobot": {
            "version": lerobot.__version__,
            "n_action_steps": sampler.n_action_steps,  # what LeRobot's own select_action executes of a chunk
            "features": {k: list(v) for k, v in features.states.items()} | dict(features.cameras),
            "dataset": root.name,
        },
    }
    return sampler, metadata


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("policy", help="a LeRobot policy folder (config.json, model.safetensors, processors)")
    parser.add_argument(
        "--dataset", default=None, help="the LeRobotDataset it trained on (default: train_config.json's)"
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="0.0.0.0 exposes it to the network: set an api key then"
    )
    parser.add_argument("--port", type=int, default=8000, help="0: any free port (printed when it serves)")
    parser.add_argument("--api-key-env", default=None, help="the environment variable that holds the api key")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--torch-threads", type=int, default=1)
    args = parser.parse_args()
    from vla.deploy.server import PolicyServer, ServeConfig

    torch.set_num_threads(args.torch_threads)
    try:
        sampler, metadata = load(args.policy, args.dataset, args.device)
        api_key = os.environ.get(args.api_key_env) if args.api_key_env else None
        if args.api_key_env and not api_key:
            raise ServeError(f"--api-key-env {args.api_key_env}: that environment variable is not set")
        cfg = ServeConfig(host=args.host, port=args.port, api_key=api_key, mode="sample")
    except ServeError as err:
        sys.exit(f"serve_lerobot: {err}")
    PolicyServer(sampler, cfg, None, metadata).serve_forever()


if __name__ == "__main__":
    main()
