"""robosuite environments: one wrapped env, task facts, rendering set-up."""

from vla.envs.rendering import configure_gl

configure_gl()  # MuJoCo reads MUJOCO_GL when it is first imported: choose before anything imports it

from vla.envs.robosuite_env import EnvConfig, RobosuiteEnv  # noqa: E402
from vla.envs.tasks import TASKS, TaskSpec, get_task  # noqa: E402

__all__ = ["TASKS", "EnvConfig", "RobosuiteEnv", "TaskSpec", "get_task"]
