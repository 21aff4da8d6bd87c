"""Evaluate a checkpoint with any strategies: `python scripts/evaluate.py ckpt_path=... strategy=[fixed,aac]`."""

import hydra
from omegaconf import DictConfig

import vla.utils.resolvers  # noqa: F401  (registers ${dirname:...} before Hydra composes)
from vla.utils.cli import run_cli
from vla.utils.trust import permission_from_cli


@hydra.main(version_base="1.3", config_path="../configs", config_name="evaluate")
def main(cfg: DictConfig) -> None:
    from vla.evaluate import evaluate  # torch and the simulator load here, not for --help

    permission_from_cli(cfg)
    evaluate(cfg)


if __name__ == "__main__":
    run_cli(main)
