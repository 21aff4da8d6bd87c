"""Train a policy and compare chunking strategies in rollouts: `python scripts/train.py [overrides]`."""

import hydra
from omegaconf import DictConfig

from vla.train import train
from vla.utils.cli import run_cli
from vla.utils.trust import permission_from_cli


@hydra.main(version_base="1.3", config_path="../configs", config_name="train")
def main(cfg: DictConfig) -> float | None:
    permission_from_cli(cfg)
    metrics = train(cfg)
    return metrics.get(cfg.get("optimized_metric", ""), None)


if __name__ == "__main__":
    run_cli(main)
