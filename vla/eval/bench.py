"""Timing helpers for the benchmark scripts (medians after warm-up, so one slow call does not count)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence

import torch

from vla.policy import FlowPolicy
from vla.utils.cli import CONFIG_DIR


def median_ms(fn: Callable[[], object], repeats: int, warmup: int = 3, sync: bool = False) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        if sync:
            torch.cuda.synchronize()
        start = time.perf_counter()
        fn()
        if sync:
            torch.cuda.synchronize()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def replan_ms(policy: FlowPolicy, obs: Mapping, samples: Sequence[int], repeats: int = 20) -> list[float]:
    """Milliseconds of one `sample_chunks` call (one replan of one env) for each number of samples."""
    sync = policy.state_normalizer.offset.is_cuda
    return [
        median_ms(lambda n=n: policy.sample_chunks(obs, n, seeds=[0]), repeats, sync=sync) for n in samples
    ]


def bench_policy(model: str = "flow_mlp", overrides: Sequence[str] = (), ckpt: str | None = None):
    """(policy, one observation of the default env as a batch of one, what it is) for the benchmark
    scripts: a checkpoint (a .ckpt, a pretrained dir or a hub id: `load_any`), or configs/model/<model>.yaml
    with random weights (timing depends on the architecture, not the weights)."""
    from hydra import compose, initialize_config_dir

    from vla.envs import env_config
    from vla.envs.make import make_env
    from vla.persist.load import load_any
    from vla.policy import PolicyConfig
    from vla.types import DataSpec
    from vla.utils.config import build_dataclass, to_plain

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"model={model}", *overrides])
    env_cfg = env_config(cfg.env, "env")
    env = make_env(env_cfg)
    obs = {k: v[None] for k, v in env_cfg.observe(env.reset(0)).items()}  # what a policy reads
    obs["instruction"] = [env.instruction]
    env.close()
    if ckpt:
        return load_any(ckpt), obs, f"checkpoint {ckpt}"
    policy_cfg = build_dataclass(PolicyConfig, to_plain(cfg.model.policy), "model.policy")
    spec = DataSpec({k: int(obs[k].shape[-1]) for k in policy_cfg.state_keys}, 7)
    policy = FlowPolicy(policy_cfg, spec)
    states = torch.cat([torch.as_tensor(obs[k], dtype=torch.float32) for k in policy_cfg.state_keys], -1)
    policy.fit_normalizers(states.repeat(2, 1) + torch.tensor([[0.0], [1.0]]), torch.rand(8, 7) * 2 - 1)
    return policy.eval(), obs, f"model={model} (random weights)"
