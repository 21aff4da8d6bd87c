"""The Hydra callback (configured once, in configs/hydra/default.yaml) that remembers the directory of the
run or sweep Hydra starts: Hydra resets its HydraConfig when the job returns or raises, and the last line
`run_cli` logs names that directory. Only Hydra's entry points import this module (it imports Hydra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig

_started: list[Path] = []  # the directory of the latest run or sweep started in this process


def output_dir() -> Path | None:
    """Where the run (or, for `-m`, the sweep) Hydra started in this process writes; None before one."""
    return _started[-1] if _started else None


def remember(path: Path) -> None:
    _started[:] = [path]


class RunDirectory(Callback):
    """Remembers a run's output directory as its job starts, and a sweep's directory as the sweep starts
    (the sweep's jobs, each in a subdirectory of it, leave it be)."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        remember(Path(str(config.hydra.sweep.dir)).absolute())

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            remember(Path(str(config.hydra.runtime.output_dir)))
