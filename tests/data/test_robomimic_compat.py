"""env_args of robosuite 1.5 (ours) and 1.4-era (robomimic's datasets) both rebuild a working 1.5 env."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from vla.data.hdf5 import write_dataset
from vla.data.robomimic_compat import env_kwargs_from_env_args, make_env_from_dataset
from vla.envs import EnvConfig
from vla.envs.robosuite_env import env_args

# The shape of env_args in robomimic's v0.1 datasets (robosuite 1.2 names: damping, control_delta).
LEGACY_ENV_ARGS = {
    "env_name": "Lift",
    "type": 1,
    "env_kwargs": {
        "has_renderer": False,
        "has_offscreen_renderer": True,
        "ignore_done": True,
        "use_object_obs": True,
        "use_camera_obs": False,
        "control_freq": 20,
        "controller_configs": {
            "type": "OSC_POSE",
            "input_max": 1,
            "input_min": -1,
            "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
            "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
            "kp": 150,
            "damping": 1,
            "impedance_mode": "fixed",
            "kp_limits": [0, 300],
            "damping_limits": [0, 10],
            "position_limits": None,
            "orientation_limits": None,
            "uncouple_pos_ori": True,
            "control_delta": True,
            "interpolation": None,
            "ramp_ratio": 0.2,
        },
        "robots": ["Panda"],
        "camera_depths": False,
        "camera_heights": 84,
        "camera_widths": 84,
        "reward_shaping": False,
    },
}


def _make_and_step(env_name: str, kwargs: dict):
    import robosuite

    env = robosuite.make(env_name, **kwargs)
    try:
        obs = env.reset()
        assert env.action_dim == 7
        obs, reward, _, _ = env.step(np.zeros(env.action_dim))
        assert np.isfinite(obs["cube_pos"]).all() and np.isfinite(reward)
        return env.robots[0].part_controllers["right"]
    finally:
        env.close()


def test_our_env_args_round_trip() -> None:
    args = json.loads(json.dumps(env_args(EnvConfig()), default=str))  # as stored in a file
    env_name, kwargs = env_kwargs_from_env_args(args)
    assert env_name == "Lift"
    assert kwargs == args["env_kwargs"], "a robosuite 1.5 config must pass through unchanged"
    controller = _make_and_step(env_name, kwargs)
    assert controller.input_type == "delta"


def test_legacy_env_args_convert_to_a_composite_controller() -> None:
    original = copy.deepcopy(LEGACY_ENV_ARGS)
    env_name, kwargs = env_kwargs_from_env_args(LEGACY_ENV_ARGS)
    assert original == LEGACY_ENV_ARGS, "the input must not be modified"
    controllers = kwargs["controller_configs"]
    assert controllers["type"] == "BASIC"
    arm = controllers["body_parts"]["right"]
    assert arm["type"] == "OSC_POSE" and arm["gripper"] == {"type": "GRIP"}
    assert arm["damping_ratio"] == 1 and arm["damping_ratio_limits"] == [0, 10] and arm["kp"] == 150
    assert arm["input_type"] == "delta" and arm["input_ref_frame"] == "world"
    assert not {"damping", "damping_limits", "control_delta"} & set(arm)
    assert kwargs["lite_physics"] is False  # robosuite's switch for <= 1.4.1 dynamics
    controller = _make_and_step(env_name, kwargs)
    np.testing.assert_allclose(controller.kd, 2 * np.sqrt(150.0))  # damping_ratio 1 reached the controller
    assert controller.input_ref_frame == "world"


def test_legacy_keys_are_renamed_or_dropped() -> None:
    args = copy.deepcopy(LEGACY_ENV_ARGS)
    args["env_version"] = "1.4.1"
    args["env_kwargs"].update(mount_types="default", not_a_robosuite_kwarg=3)
    args["env_kwargs"]["controller_configs"] = {"type": "OSC_POSE", "damping": 0.5, "control_delta": False}
    _, kwargs = env_kwargs_from_env_args(args)
    assert "not_a_robosuite_kwarg" not in kwargs and "mount_types" not in kwargs
    assert kwargs["base_types"] == "default"
    arm = kwargs["controller_configs"]["body_parts"]["right"]
    assert arm["damping_ratio"] == 0.5 and arm["input_type"] == "absolute"
    assert arm["interpolation"] is None, "missing keys come from robosuite's defaults for the type"


def test_make_env_from_dataset(tmp_path: Path) -> None:
    path = tmp_path / "legacy.hdf5"
    write_dataset(path, [], LEGACY_ENV_ARGS)
    env = make_env_from_dataset(path, has_offscreen_renderer=False)
    try:
        env.reset()
        obs, _, _, _ = env.step(np.zeros(env.action_dim))
        assert "cube_pos" in obs and env.lite_physics is False
    finally:
        env.close()


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"type": 2}, r"env_args\['type'\]"),
        ({"env_name": "NotAnEnv"}, r"env_args\['env_name'\]"),
        ({"env_version": "0.3"}, r"env_args\['env_version'\]"),
        (
            {"env_kwargs": {"robots": "Panda", "controller_configs": {"type": "OSC_FOO"}}},
            "controller_configs",
        ),
        (
            {"env_kwargs": {"robots": "Panda", "controller_configs": {"type": "NOPE", "body_parts": {}}}},
            "controller_configs",
        ),
        ({"env_kwargs": ["not", "a", "mapping"]}, r"env_args\['env_kwargs'\]"),
    ],
)
def test_unconvertible_env_args_name_the_key(patch: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        env_kwargs_from_env_args({**LEGACY_ENV_ARGS, **patch})
