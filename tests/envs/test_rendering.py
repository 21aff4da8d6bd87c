"""Offscreen rendering works without MUJOCO_GL set, even after a camera-less env imported MuJoCo."""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
from vla.data.collect import collect_demos  # imports the experts (and robosuite) before vla.envs
from vla.envs import EnvConfig, RobosuiteEnv
RobosuiteEnv(EnvConfig(task="Lift"))
env = RobosuiteEnv(EnvConfig(task="Lift", cameras=["agentview"], image_size=16))
image = env.reset(0)["agentview_image"]
assert image.shape == (16, 16, 3) and image.dtype.name == "uint8" and image.std() > 0
print("rendered")
"""


def test_rendering_needs_no_environment_variable() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and "rendered" in out.stdout, out.stderr[-2000:]


SHARED_PROCESS = """
import numpy as np
from vla.envs import EnvConfig, RobosuiteEnv
cfg = dict(cameras=["agentview"], image_size=32)
alone = RobosuiteEnv(EnvConfig(task="Lift", **cfg))
expected = alone.reset(3)["agentview_image"]
lift = RobosuiteEnv(EnvConfig(task="Lift", **cfg))
door = RobosuiteEnv(EnvConfig(task="Door", **cfg))  # created last: its GL context is the current one
seen = lift.reset(3)["agentview_image"]
door.reset(3)
assert np.array_equal(seen, expected), np.abs(seen.astype(int) - expected).mean()
print("same image")
"""


def test_camera_envs_in_one_process_each_render_their_own_scene() -> None:
    """robosuite never makes a render context current: without RobosuiteEnv doing it, the Lift env drew
    through the Door env's GL context (a mean pixel error of 0.36 here)."""
    out = subprocess.run([sys.executable, "-c", SHARED_PROCESS], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and "same image" in out.stdout, out.stderr[-2000:]
