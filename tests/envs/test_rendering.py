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
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "rendered" in out.stdout, out.stderr[-2000:]
