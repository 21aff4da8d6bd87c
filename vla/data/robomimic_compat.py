"""Rebuild the env of a robomimic-format dataset under robosuite 1.5, whichever robosuite wrote it.

A dataset's `data.attrs["env_args"]` is `{"env_name", "type", "env_version"?, "env_kwargs"}` with
`env_kwargs` the keyword arguments of `robosuite.make`. Two shapes of `controller_configs` occur:

- robosuite <= 1.4: one *part* controller for the arm, e.g. `{"type": "OSC_POSE", "kp": 150,
  "damping": 1, "control_delta": true, ...}` (robosuite 1.2 names; 1.4 has `damping_ratio`);
- robosuite 1.5: a *composite* controller, `{"type": "BASIC", "body_parts": {"right": {"type":
  "OSC_POSE", ..., "gripper": {"type": "GRIP"}}, ...}}`.

`env_kwargs_from_env_args` turns the first into the second (the robot's BASIC composite with its arm
parts replaced by the dataset's settings, old key names translated), passes 1.5 configs through, drops
keys the 1.5 env does not take, and raises ValueError naming what it cannot convert.

    env_name, kwargs = env_kwargs_from_env_args(read_env_args("lift_ph_low_dim.hdf5"))
    env = robosuite.make(env_name, **kwargs)          # or: make_env_from_dataset(path)
"""

from __future__ import annotations

import copy
import inspect
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from vla.data.hdf5 import read_env_args

log = logging.getLogger(__name__)

ROBOSUITE_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE (2: gym, 3: iGibson)
PART_CONTROLLER_TYPES = (
    "OSC_POSE",
    "OSC_POSITION",
    "IK_POSE",
    "JOINT_POSITION",
    "JOINT_VELOCITY",
    "JOINT_TORQUE",
)
ARM_PARTS = ("right", "left")  # how 1.5 composite configs name arms (after flattening "arms")
# robosuite <= 1.4 part-controller keys -> 1.5 names (same meaning)
_RENAMED_PART_KEYS = {"damping": "damping_ratio", "damping_limits": "damping_ratio_limits"}
# robosuite <= 1.4 env keys -> 1.5 names
_RENAMED_ENV_KEYS = {"mount_types": "base_types"}


def env_kwargs_from_env_args(env_args: Mapping) -> tuple[str, dict]:
    """(env_name, kwargs for `robosuite.make` under robosuite 1.5) from a dataset's `env_args`."""
    if not isinstance(env_args, Mapping):
        raise ValueError(f"env_args must be a mapping, got {type(env_args).__name__}")
    env_type = env_args.get("type", ROBOSUITE_TYPE)
    if env_type != ROBOSUITE_TYPE:
        raise ValueError(
            f"env_args['type'] is {env_type!r}: not a robosuite env (robomimic type {ROBOSUITE_TYPE}); "
            f"only robosuite datasets can be rebuilt"
        )
    env_name = env_args.get("env_name")
    if not isinstance(env_name, str) or not env_name:
        raise ValueError(f"env_args['env_name'] must be a non-empty string, got {env_name!r}")
    version = _version(env_args.get("env_version"))
    if version is not None and version < (1, 0):
        raise ValueError(
            f"env_args['env_version'] is {env_args['env_version']!r}: robosuite 0.x datasets (other env and "
            f"camera kwargs) cannot be converted"
        )
    env_cls = _env_class(env_name)
    raw_kwargs = env_args.get("env_kwargs") or {}
    if not isinstance(raw_kwargs, Mapping):
        raise ValueError(f"env_args['env_kwargs'] must be a mapping, got {type(raw_kwargs).__name__}")
    kwargs = copy.deepcopy(dict(raw_kwargs))
    if kwargs.get("env_name", env_name) != env_name:
        raise ValueError(
            f"env_args['env_kwargs']['env_name'] is {kwargs['env_name']!r} but env_args['env_name'] is {env_name!r}"
        )
    kwargs.pop("env_name", None)
    for old, new in _RENAMED_ENV_KEYS.items():
        if old in kwargs:
            value = kwargs.pop(old)
            kwargs.setdefault(new, value)

    controllers = kwargs.get("controller_configs")
    legacy = (version is not None and version < (1, 5)) or _has_part_config(controllers)
    if controllers is not None:
        kwargs["controller_configs"] = _convert_controllers(controllers, kwargs.get("robots"))
    if legacy:
        # robosuite 1.5 documents lite_physics=False as the way to keep <= 1.4.1 dynamics.
        kwargs.setdefault("lite_physics", False)

    accepted = _accepted_kwargs(env_cls)
    if accepted is not None:
        dropped = sorted(k for k in kwargs if k not in accepted)
        if dropped:
            log.warning("robosuite %s %s does not take %s: dropped", _rs_version(), env_name, dropped)
        kwargs = {k: v for k, v in kwargs.items() if k in accepted}
    if "robots" not in kwargs:
        raise ValueError(f"env_args['env_kwargs'] has no 'robots' for {env_name}")
    return env_name, kwargs


def make_env_from_dataset(path: str | Path, **overrides: Any):
    """The robosuite env that a robomimic-format file was collected in; `overrides` update its kwargs
    (e.g. `has_offscreen_renderer=True`)."""
    import robosuite

    env_name, kwargs = env_kwargs_from_env_args(read_env_args(path))
    kwargs.update(overrides)
    return robosuite.make(env_name, **kwargs)


# controllers ----------------------------------------------------------------------------------------
def _is_part_config(config: Any) -> bool:
    return isinstance(config, Mapping) and "body_parts" not in config and "type" in config


def _has_part_config(controllers: Any) -> bool:
    if isinstance(controllers, list | tuple):
        return any(_is_part_config(c) for c in controllers)
    return _is_part_config(controllers)


def _convert_controllers(controllers: Any, robots: Any) -> Any:
    robot_list = [robots] if isinstance(robots, str) else list(robots or [])
    if isinstance(controllers, str):
        return controllers  # a composite controller name or json path: robosuite resolves it
    if isinstance(controllers, list | tuple):
        if robot_list and len(controllers) != len(robot_list):
            raise ValueError(
                f"env_args['env_kwargs']['controller_configs'] lists {len(controllers)} configs "
                f"for {len(robot_list)} robots"
            )
        return [
            _convert_one(c, robot_list[i] if robot_list else None, f"controller_configs[{i}]")
            for i, c in enumerate(controllers)
        ]
    if _is_part_config(controllers) and len(robot_list) > 1:  # one arm config shared by every robot
        return [_convert_one(controllers, r, "controller_configs") for r in robot_list]
    return _convert_one(controllers, robot_list[0] if robot_list else None, "controller_configs")


def _convert_one(config: Any, robot: str | None, where: str) -> dict:
    from robosuite.controllers import (
        ALL_COMPOSITE_CONTROLLERS,
        load_composite_controller_config,
        load_part_controller_config,
    )

    if not isinstance(config, Mapping):
        raise ValueError(f"env_args['env_kwargs']['{where}'] must be a mapping, got {type(config).__name__}")
    config = copy.deepcopy(dict(config))
    if "body_parts" in config:  # robosuite 1.5 composite: through, after a check
        if config.get("type") not in ALL_COMPOSITE_CONTROLLERS:
            raise ValueError(
                f"env_args['env_kwargs']['{where}']['type'] is {config.get('type')!r}; robosuite 1.5 "
                f"composite controllers are {sorted(ALL_COMPOSITE_CONTROLLERS)}"
            )
        return config
    if config.get("type") not in PART_CONTROLLER_TYPES:
        raise ValueError(
            f"env_args['env_kwargs']['{where}']['type'] is {config.get('type')!r}: neither a robosuite 1.4 "
            f"part controller {list(PART_CONTROLLER_TYPES)} nor a 1.5 composite (with 'body_parts')"
        )
    # The dataset's settings over robosuite's defaults for that controller type (1.5 needs keys that
    # older datasets may lack, e.g. `interpolation`).
    arm = {**load_part_controller_config(default_controller=config["type"]), **_part_to_v15(config)}
    composite = load_composite_controller_config(controller="BASIC", robot=robot)
    for part in ARM_PARTS:
        if part in composite["body_parts"]:
            gripper = composite["body_parts"][part].get("gripper", {"type": "GRIP"})
            composite["body_parts"][part] = {**copy.deepcopy(arm), "gripper": arm.get("gripper", gripper)}
    return composite


def _part_to_v15(part: dict) -> dict:
    """A robosuite <= 1.4 part controller config with 1.5 key names."""
    out = dict(part)
    for old, new in _RENAMED_PART_KEYS.items():
        if old in out:
            value = out.pop(old)
            out.setdefault(new, value)
    if "control_delta" in out:
        delta = out.pop("control_delta")
        out.setdefault("input_type", "delta" if delta else "absolute")
    if out["type"] in ("OSC_POSE", "OSC_POSITION"):
        out.setdefault("input_type", "delta")
        out.setdefault("input_ref_frame", "world")  # <= 1.4 OSC applied its deltas in the world frame
    return out


# envs -----------------------------------------------------------------------------------------------
def _env_class(env_name: str) -> type:
    import robosuite  # noqa: F401  (registers the envs)
    from robosuite.environments.base import REGISTERED_ENVS

    if env_name not in REGISTERED_ENVS:
        raise ValueError(
            f"env_args['env_name'] is {env_name!r}: not a robosuite {_rs_version()} env; "
            f"known: {sorted(REGISTERED_ENVS)}"
        )
    return REGISTERED_ENVS[env_name]


def _accepted_kwargs(env_cls: type) -> set[str] | None:
    """Keyword names the env's constructor chain accepts; None when it takes any (**kwargs to the end)."""
    names: set[str] = set()
    for cls in env_cls.__mro__:
        if "__init__" not in cls.__dict__:
            continue
        params = inspect.signature(cls.__dict__["__init__"]).parameters.values()
        names |= {
            p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name != "self"
        }
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            return names
    return None


def _version(value: Any) -> tuple[int, ...] | None:
    if value is None:
        return None
    parts = []
    for piece in str(value).split(".")[:3]:
        digits = "".join(ch for ch in piece if ch.isdigit())
        if not digits:
            break
        parts.append(int(digits))
    return tuple(parts) or None


def _rs_version() -> str:
    import robosuite

    return robosuite.__version__
