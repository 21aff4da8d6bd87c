"""Waypoint experts on OSC_POSE deltas, with seeded randomness so that demos are multimodal.

AAC's entropy signal and BID's mode selection mean nothing on perfectly deterministic data, so
every expert draws its waypoints, speeds, pauses and action noise from a per-episode generator.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

OPEN, CLOSE = -1.0, 1.0
POS_SCALE = 0.05  # OSC_POSE: input 1.0 moves the target 5 cm in one control step
ROT_SCALE = 0.5  # and 0.5 rad


@dataclass
class ExpertNoise:
    """How varied the demonstrations are. All zeros gives a deterministic expert."""

    action_std: float = 0.05  # Gaussian noise on the arm's delta inputs
    speed_range: tuple[float, float] = (0.5, 1.0)  # max |input| per axis, drawn per episode
    pause_range: tuple[int, int] = (0, 6)  # extra steps held at a waypoint
    waypoint_jitter: float = 0.01  # metres, per waypoint


class ScriptedExpert(ABC):
    """Drives the arm through task phases from simulator object poses. `env` is a robosuite env."""

    def __init__(self, rng: np.random.Generator, noise: ExpertNoise | None = None) -> None:
        self.rng = rng
        self.noise = noise or ExpertNoise()
        self.speed = 1.0

    def reset(self, env, obs: dict) -> None:
        lo, hi = self.noise.speed_range
        self.speed = float(self.rng.uniform(lo, hi))
        self.plan(env, obs)

    @abstractmethod
    def plan(self, env, obs: dict) -> None:
        """Draw this episode's random choices."""

    @abstractmethod
    def act(self, env, obs: dict) -> np.ndarray:
        """The 7-D action [dx, dy, dz, rx, ry, rz, g] in [-1, 1] for this step."""

    # helpers for subclasses -------------------------------------------------------------
    def jitter(self, size: int = 3) -> np.ndarray:
        return self.rng.normal(0.0, self.noise.waypoint_jitter, size)

    def pause(self) -> int:
        lo, hi = self.noise.pause_range
        return int(self.rng.integers(lo, hi + 1))

    def move_towards(self, eef_pos: np.ndarray, target: np.ndarray, gripper: float, rot=None) -> np.ndarray:
        delta = (np.asarray(target) - np.asarray(eef_pos)) / POS_SCALE
        delta = np.clip(delta, -self.speed, self.speed)
        action = np.zeros(7)
        action[:3] = delta + self.rng.normal(0.0, self.noise.action_std, 3)
        if rot is not None:
            action[3:6] = rot
        action[6] = gripper
        return np.clip(action, -1.0, 1.0)


EXPERTS: dict[str, Callable[..., ScriptedExpert]] = {}


def register_expert(task: str):
    def wrap(cls):
        EXPERTS[task] = cls
        return cls

    return wrap


def make_expert(task: str, rng: np.random.Generator, noise: ExpertNoise | None = None) -> ScriptedExpert:
    if task not in EXPERTS:
        raise ValueError(f"no scripted expert for task {task!r}; available: {sorted(EXPERTS)}")
    return EXPERTS[task](rng, noise)
