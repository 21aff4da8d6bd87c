"""robosuite environments: one wrapped env, task facts, rendering set-up."""

from vla.envs.robosuite_env import EnvConfig, RobosuiteEnv
from vla.envs.tasks import TASKS, TaskSpec, get_task

__all__ = ["TASKS", "EnvConfig", "RobosuiteEnv", "TaskSpec", "get_task"]
