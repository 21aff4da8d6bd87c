"""The one place loggers are made: progress and diagnostics go through them, and only global rank zero
records, so a run on several GPUs or nodes says each thing once. Results, tables and banners are printed
to stdout instead. Lightning is never imported here (evaluating and serving run without it); its rank is
read once it has loaded, since its strategy sets the global rank only at set-up."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Mapping, MutableMapping
from typing import Any

# the variables launchers set, in the order Lightning reads them (SLURM_PROCID can be set by a SLURM job
# that does not manage the processes, so the launcher's own RANK and LOCAL_RANK come first)
RANK_VARIABLES = ("RANK", "LOCAL_RANK", "SLURM_PROCID", "JSM_NAMESPACE_RANK")
LIGHTNING_RANK_MODULE = "lightning_utilities.core.rank_zero"


def env_rank(environ: Mapping[str, str] = os.environ) -> int:
    """The process rank the launcher put in the environment (the first of RANK_VARIABLES set), else 0."""
    for key in RANK_VARIABLES:
        value = environ.get(key)
        if value is not None:
            return _parse_rank(key, value)
    return 0


def _parse_rank(key: str, value: str) -> int:
    rank = int(value) if value.strip().isdecimal() else -1
    if rank < 0:
        raise ValueError(f"environment variable {key}={value!r}: expected a process rank (0, 1, ...)")
    return rank


def lightning_rank() -> int | None:
    """`rank_zero_only.rank` when Lightning has loaded and set it, else None; never imports Lightning."""
    module = sys.modules.get(LIGHTNING_RANK_MODULE)
    rank = getattr(getattr(module, "rank_zero_only", None), "rank", None)
    return rank if isinstance(rank, int) else None


def global_rank() -> int:
    """This process's global rank: Lightning's when it runs the job, else the launcher's environment."""
    rank = lightning_rank()
    return env_rank() if rank is None else rank


class RankZeroLogger(logging.LoggerAdapter):
    """A logger whose records are made on global rank zero only; the rank is asked at each call, since
    Lightning sets it after the logger was made."""

    def __init__(self, logger: logging.Logger, rank: Callable[[], int] = global_rank) -> None:
        super().__init__(logger, {})
        self.rank = rank

    def process(self, msg: Any, kwargs: MutableMapping[str, Any]) -> tuple[Any, MutableMapping[str, Any]]:
        kwargs.setdefault("stacklevel", 2)  # the record names the caller, not this adapter
        return msg, kwargs

    def log(self, level: int, msg: Any, *args: Any, **kwargs: Any) -> None:
        if self.isEnabledFor(level) and self.rank() == 0:
            msg, kwargs = self.process(msg, kwargs)
            self.logger.log(level, msg, *args, **kwargs)


def get_logger(name: str) -> RankZeroLogger:
    """The rank-zero logger for module `name` (pass `__name__`); Hydra's job logging shows it on the
    console and in the run's .log file."""
    return RankZeroLogger(logging.getLogger(name))
