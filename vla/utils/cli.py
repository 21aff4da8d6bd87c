"""What the thin scripts share: config-group choices checked before Hydra composes, and a Ctrl-C that
ends with one line instead of a traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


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


def run_cli(main: Callable[[], object], config_dir: Path = CONFIG_DIR) -> None:
    """Run a Hydra entry point: group choices checked first; Ctrl-C exits 130 after what the job said."""
    check_group_choices(sys.argv[1:], config_dir)
    try:
        main()
    except ReportedInterrupt:
        raise SystemExit(130) from None
    except KeyboardInterrupt:
        print("interrupted (Ctrl-C): what was finished is saved; the same command resumes", file=sys.stderr)
        raise SystemExit(130) from None
