"""The robosuite tasks as gymnasium envs: `gymnasium.make("vla/Lift-v0")` once `vla` is imported (it
registers every task), or `gymnasium.make("vla.envs.gym:vla/Lift-v0")` from anywhere.

Observations are a Dict of float32 state arrays under the kind's canonical feature names (`eef_pos`,
`object_state`: vla.envs.features; `state_keys`) and uint8 camera images when `cameras` (the simulator's
camera names, `agentview`) are given, under their features (`image.agentview`, `image.wrist`), actions
the 7-D OSC delta in [-1, 1]. `reset(seed=s)` is `RobosuiteEnv.reset(s)`: the same initial state the
benchmark's episodes start from; without a seed one is drawn from the env's own generator.
`options={"episode_seed": s}` takes any of our episode seeds, also the negative ones that start a LIBERO
task from its official init states (`vla.envs.libero.official_seed`). On a LIBERO task,
`options={"sim_state": s}` starts from a simulator state that `get_state()` returned.
`terminated` is task success, `truncated` the rollout cap (`max_steps=`; the task's own by default), which
the registered spec also carries as `max_episode_steps` (`lerobot-eval` reads it). `obs_format="lerobot"`
gives LeRobot's gym observation keys: `agent_pos` (the state keys concatenated) and `pixels` ({camera:
image}, by the simulator's camera name, `agentview`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from vla.envs.config import env_config
from vla.envs.features import canonical_name, refuse_raw
from vla.envs.gym_ids import register_all
from vla.envs.make import make_env
from vla.utils.config import CAP_MEANING

STATE_KEYS = ("eef_pos", "eef_quat", "gripper_qpos", "object_state")  # canonical (vla.envs.features)
OBS_FORMATS = ("vla", "lerobot")  # our keys, or LeRobot's gym keys (`agent_pos`, `pixels`)


class VLAEnv(gymnasium.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task: str = "Lift",
        state_keys: tuple[str, ...] = STATE_KEYS,
        cameras: tuple[str, ...] = (),
        image_size: int = 84,
        max_steps: int | None = None,
        render_mode: str | None = None,
        render_camera: str = "agentview",
        render_size: int = 128,
        obs_format: str = "vla",
        **renamed: Any,
    ) -> None:
        if "horizon" in renamed:
            raise TypeError(f"VLAEnv: horizon= is now max_steps= ({CAP_MEANING})")
        if renamed:
            raise TypeError(f"VLAEnv got unexpected keyword argument(s) {sorted(renamed)}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if obs_format not in OBS_FORMATS:
            raise ValueError(f"obs_format must be one of {OBS_FORMATS}, got {obs_format!r}")
        self.obs_format = obs_format
        self.render_mode = render_mode
        cfg = env_config(
            {
                "task": task,
                "cameras": list(cameras),
                "image_size": image_size,
                "max_steps": max_steps,
                "video_camera": render_camera if render_mode else None,
                "video_size": render_size,
            }
        )  # the kind that has `task`: a gymnasium id names its task alone
        refuse_raw(state_keys, "VLAEnv.state_keys")
        self.env, self.kind = make_env(cfg), type(cfg)
        self.state_keys = tuple(state_keys)
        self._views = {canonical_name(f"{c}_image"): c for c in cameras}  # `image.agentview`: `agentview`
        self.cameras = tuple(self._views)
        first = self.kind.observe(self.env.reset(0))
        missing = [k for k in (*self.state_keys, *self.cameras) if k not in first]
        if missing:
            raise ValueError(f"vla/{task}: the env has no observation {missing} (it has {sorted(first)})")
        boxes: dict[str, spaces.Space] = {
            k: spaces.Box(-np.inf, np.inf, shape=np.shape(first[k]), dtype=np.float32)
            for k in self.state_keys
        }
        boxes |= {k: spaces.Box(0, 255, shape=np.shape(first[k]), dtype=np.uint8) for k in self.cameras}
        if obs_format == "lerobot":  # LeRobot's gym envs: one `agent_pos` vector and the cameras as `pixels`
            width = sum(int(np.prod(np.shape(first[k]))) for k in self.state_keys)
            boxes = {"agent_pos": spaces.Box(-np.inf, np.inf, shape=(width,), dtype=np.float32)}
            if self.cameras:
                boxes["pixels"] = spaces.Dict(
                    {self._views[c]: spaces.Box(0, 255, np.shape(first[c]), np.uint8) for c in self.cameras}
                )
        self.observation_space = spaces.Dict(boxes)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.env.action_dim,), dtype=np.float32)

    def _observe(self, raw: dict) -> dict:
        raw = self.kind.observe(raw)  # the kind's canonical feature names
        out = {k: np.asarray(raw[k], dtype=np.float32) for k in self.state_keys}
        cameras = {k: np.asarray(raw[k], dtype=np.uint8) for k in self.cameras}
        if self.obs_format == "lerobot":
            lerobot: dict = {"agent_pos": np.concatenate([out[k].reshape(-1) for k in self.state_keys])}
            if cameras:
                lerobot["pixels"] = {self._views[k]: v for k, v in cameras.items()}
            return lerobot
        return out | cameras

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(2**31 - 1))
        options = dict(options or {})
        if "episode_seed" in options:  # any of our seeds, e.g. a LIBERO official state's (< 0)
            episode_seed = int(options.pop("episode_seed"))
        raw = self.env.reset(episode_seed, options=options or None)  # a start state: LIBERO kinds only
        return self._observe(raw), {"seed": episode_seed, "instruction": self.env.instruction}

    def get_state(self) -> np.ndarray:
        """The simulator state now: what `reset(options={"sim_state": ...})` takes (LIBERO tasks)."""
        return self.env.get_state()

    def step(self, action) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        raw, reward, _, info = self.env.step(np.asarray(action, dtype=np.float64))
        success = bool(info["success"])
        return self._observe(raw), reward, success, bool(info["truncated"]) and not success, info

    def render(self) -> np.ndarray | None:
        return self.env.render_frame() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.env.close()


register_all()
