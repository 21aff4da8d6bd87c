"""The gymnasium face of the robosuite tasks: gymnasium's own checker, and seeded resets equal to the
benchmark env's."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")


def test_vla_lift_passes_gymnasiums_env_checker_and_resets_like_our_env() -> None:
    from gymnasium.utils.env_checker import check_env

    import vla  # noqa: F401  (registers vla/<Task>-v0)
    from vla.envs import EnvConfig, RobosuiteEnv

    env = gymnasium.make("vla/Lift-v0")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=123)
    ours = RobosuiteEnv(EnvConfig(task="Lift")).reset(123)
    assert sorted(obs) == ["eef_pos", "eef_quat", "gripper_qpos", "object_state"]  # canonical features
    ours = EnvConfig(task="Lift").observe(ours)
    for key, value in obs.items():
        np.testing.assert_allclose(value, np.asarray(ours[key], np.float32), err_msg=key)
    assert info["seed"] == 123 and "lift" in info["instruction"].lower()
    obs, _reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and not terminated and not truncated
    env.close()


def test_every_task_is_registered() -> None:
    import vla.envs.gym  # noqa: F401
    from vla.envs.tasks import TASKS

    assert {f"vla/{t}-v0" for t in TASKS} <= set(gymnasium.registry)


def test_the_spec_carries_the_cap_and_lerobot_keys_are_an_option() -> None:
    """lerobot-eval reads `_max_episode_steps` from the spec, and LeRobot's gym envs name their
    observations `agent_pos` and `pixels`."""
    from gymnasium.utils.env_checker import check_env

    import vla  # noqa: F401
    from vla.envs.tasks import TASKS

    assert gymnasium.spec("vla/Lift-v0").max_episode_steps == TASKS["Lift"].max_steps
    env = gymnasium.make("vla/Lift-v0", obs_format="lerobot", cameras=("agentview",), image_size=32)
    assert env.get_wrapper_attr("_max_episode_steps") == TASKS["Lift"].max_steps
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=5)
    assert set(obs) == {"agent_pos", "pixels"} and obs["pixels"]["agentview"].shape == (32, 32, 3)
    plain, _ = gymnasium.make("vla/Lift-v0", cameras=("agentview",), image_size=32).reset(seed=5)
    from vla.envs.gym import STATE_KEYS

    np.testing.assert_array_equal(obs["agent_pos"], np.concatenate([plain[k] for k in STATE_KEYS]))
    np.testing.assert_array_equal(obs["pixels"]["agentview"], plain["image.agentview"])  # a feature
    with pytest.raises(ValueError, match="obs_format must be one of"):
        gymnasium.make("vla/Lift-v0", obs_format="aloha")
    env.close()
