"""What the thin scripts share: config-group choices checked before Hydra composes, a Ctrl-C that
ends with one line instead of a traceback, and the same last log line however the job ends (its run
time and output directory), so a failed or interrupted run says where its partial output lies."""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from vla.utils.config import CAP_MEANING
from vla.utils.pylogger import get_logger

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"
log = get_logger(__name__)
LEVELS = {"finished": logging.INFO, "interrupted": logging.WARNING, "failed": logging.ERROR}


class ReportedInterrupt(KeyboardInterrupt):
    """A Ctrl-C whose job already said what it kept and how to resume."""


def group_choices(config_dir: Path, group: str) -> list[str]:
    return sorted(p.stem for p in (config_dir / group).glob("*.yaml"))


def check_group_choices(overrides: Sequence[str], config_dir: Path = CONFIG_DIR) -> None:
    """`strategy=nope` (or `strategy=[fixed,nope]`) fails here with the valid names listed, where
    Hydra would only say that it could not load 'strategy/nope'."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    args = [a for a in overrides if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(overrides=args)
    except Exception:  # a malformed override: Hydra's own message is the right one
        return
    for override in parsed:
        group = override.key_or_group
        if override.is_delete() or not (config_dir / group).is_dir():
            continue
        if override.is_sweep_override():
            values = list(override.sweep_string_iterator())
        else:
            value = override.value()
            values = value if isinstance(value, list) else [value]
        valid = group_choices(config_dir, group)
        unknown = [str(v) for v in values if v is not None and str(v) not in valid]
        if unknown:
            raise SystemExit(f"unknown {group} {unknown}: choose from {', '.join(valid)} (configs/{group}/)")


# Keys a script's command line no longer takes, and what each one is now: the rollout cap is max_steps /
# caps, `horizon` the chunk length only (vla.eval.rollout_config and vla.envs.config refuse them in configs
# too). EVERY_SCRIPT's hold for each script.
EVERY_SCRIPT = {
    "env.horizon": ("env.max_steps", CAP_MEANING),
    "data.collect.env.horizon": ("data.collect.env.max_steps", CAP_MEANING),
}
RENAMED_KEYS = {
    "evaluate": {"horizon": ("max_steps", CAP_MEANING), "horizons": ("caps", "per-task rollout caps")},
    "train": {"callbacks.rollout_eval.horizon": ("callbacks.rollout_eval.max_steps", CAP_MEANING)},
    "benchmark": {
        "horizons": ("caps", "per-task rollout caps"),
        "parts.*.horizons": ("parts.*.caps", "its caps"),
    },
}


def check_renamed_keys(overrides: Sequence[str], script: str) -> None:
    """`horizons=...` on evaluate's command line fails here naming the key it is now, where Hydra would
    only say that the key is not in the config."""
    renamed = {**EVERY_SCRIPT, **RENAMED_KEYS.get(script, {})}
    for arg in overrides:
        key = arg.partition("=")[0].lstrip("+~")
        head, _, last = key.rpartition(".")
        pattern = key if key in renamed else f"{head.rpartition('.')[0]}.*.{last}" if "." in head else key
        if pattern in renamed:
            new, meaning = renamed[pattern]
            new = new.replace("*", head.rpartition(".")[2]) if "*" in new else new
            raise SystemExit(f"{script}: {key!r} is now {new!r} ({meaning})")


def hydra_output_dir() -> Path | None:
    """The directory of the run or sweep Hydra started (vla.utils.hydra_run.RunDirectory remembers it:
    Hydra forgets it when the job ends); None where none started (`--help`, a bad override)."""
    from vla.utils.hydra_run import output_dir  # Hydra's entry points have Hydra loaded already

    return output_dir()


def log_ending(outcome: str, seconds: float, output_dir: Path | None) -> None:
    """One line for every ending of a job: `finished`, `failed` or `interrupted`, the run time and the
    output directory. Nothing where no job started (`--help`, `--cfg`, a bad override: Hydra said why)."""
    if output_dir is not None:
        log.log(LEVELS[outcome], f"{outcome} after {seconds:.1f} s; output in {output_dir}")


def run_cli(
    main: Callable[[], object],
    config_dir: Path = CONFIG_DIR,
    *,
    clock: Callable[[], float] = time.monotonic,
    output_dir: Callable[[], Path | None] = hydra_output_dir,
) -> None:
    """Run a Hydra entry point: group choices checked first; Ctrl-C exits 130 after what the job said;
    the run time and output directory logged on success, error and Ctrl-C alike. (Hydra reports a job's
    exception itself and exits 1, which ends here as a failure.)"""
    check_group_choices(sys.argv[1:], config_dir)
    check_renamed_keys(sys.argv[1:], Path(sys.argv[0]).stem)
    start, outcome = clock(), "failed"
    try:
        main()
        outcome = "finished"
    except ReportedInterrupt:
        outcome = "interrupted"
        raise SystemExit(130) from None
    except KeyboardInterrupt:
        outcome = "interrupted"
        print("interrupted (Ctrl-C): what was finished is saved; the same command resumes", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit as done:
        outcome = "finished" if done.code in (None, 0) else "failed"
        raise
    finally:
        log_ending(outcome, clock() - start, output_dir())
