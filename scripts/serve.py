"""Serve a checkpoint to robots and other clients in openpi's websocket protocol:

    python scripts/serve.py ckpt_path=<.ckpt or pretrained dir> port=8000 [api_key=...] [strategy=fixed] [mode=chunk]

Each connection gets its own strategy state (configs/serve.yaml; vla.deploy.server).
"""

import dataclasses
import hashlib
import json
from pathlib import Path

import hydra
from omegaconf import DictConfig

import vla.utils.resolvers  # noqa: F401  (registers ${dirname:...} before Hydra composes)
from vla.utils.cli import run_cli
from vla.utils.trust import permission_from_cli


@hydra.main(version_base="1.3", config_path="../configs", config_name="serve")
def main(cfg: DictConfig) -> None:
    import torch  # torch and the policy load here, not for --help

    from vla.deploy.server import PolicyServer, ServeConfig
    from vla.persist import load_any
    from vla.utils.build import build
    from vla.utils.config import build_dataclass

    permission_from_cli(cfg)
    torch.set_num_threads(int(cfg.torch_threads))
    policy = load_any(cfg.ckpt_path).to(cfg.device)
    names = list(cfg.strategies)
    name = cfg.strategy_name or (names[0] if names else None)
    if cfg.mode == "strategy" and name not in cfg.strategies:
        raise ValueError(f"strategy_name={name!r}: not among the strategies {names} of the chosen group")
    node = cfg.strategies[name] if name else None

    def make_strategy():
        return build(node, f"strategies.{name}")

    serve = build_dataclass(
        ServeConfig,
        {k: cfg[k] for k in (f.name for f in dataclasses.fields(ServeConfig))},
        "serve",
    )
    config = json.dumps(policy.export_config(), sort_keys=True, default=str)
    metadata = {  # names the policy, never the server's filesystem
        "policy": {
            "name": Path(str(cfg.ckpt_path)).name,
            "config_hash": hashlib.sha256(config.encode()).hexdigest()[:16],
        }
    }
    if node is not None:
        metadata["strategy"] = {"name": name, **make_strategy().describe()}
    PolicyServer(policy, serve, make_strategy if node is not None else None, metadata).serve_forever()


if __name__ == "__main__":
    run_cli(main)
