"""What AAC's action entropy measures: `python scripts/entropy_probe.py dataset=<demos.hdf5>
'+checkpoints={name: path.ckpt, ...}' [flow_steps=[1,4,16]] [out_dir=docs/entropy]`.

Samples N chunks per checkpoint at the same demonstration states, splits E(t) into its terms and phases,
and writes results.md, probe.json and a figure to out_dir (vla.eval.entropy_probe, vla.report.probe).
"""

import hydra
from omegaconf import DictConfig, OmegaConf

from vla.eval.entropy_probe import run_probe
from vla.report.probe import write_probe_report
from vla.utils.cli import run_cli


@hydra.main(version_base="1.3", config_path="../configs", config_name="entropy_probe")
def main(cfg: DictConfig) -> None:
    checkpoints = OmegaConf.to_container(cfg.checkpoints, resolve=True)
    if not checkpoints:
        raise ValueError("checkpoints is empty: pass '+checkpoints={label: path/to/last.ckpt}'")
    result = run_probe(
        checkpoints,
        cfg.dataset,
        num_states=cfg.num_states,
        num_samples=cfg.num_samples,
        flow_steps=list(cfg.flow_steps),
        seed=cfg.seed,
        progress=cfg.progress,
    )
    print(write_probe_report(result, cfg.out_dir, cfg.title).read_text())


if __name__ == "__main__":
    run_cli(main)
