"""Waypoint experts on OSC_POSE deltas, with seeded randomness so that demos are multimodal.

AAC's entropy signal and BID's mode selection mean nothing on perfectly deterministic data, so
every expert draws its waypoints, speeds, pauses and action noise from a per-episode generator.
"""

from __future__ import annotations

import math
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

    action_std: float = 0.05  # Gaussian noise on the arm's delta inputs (i.i.d. per step)
    speed_range: tuple[float, float] = (0.5, 1.0)  # max |input| per axis, drawn per episode
    pause_range: tuple[int, int] = (0, 6)  # extra steps held at a waypoint
    waypoint_jitter: float = 0.01  # metres, per waypoint
    # a human-like wobble of the path: an Ornstein-Uhlenbeck offset of every target (temporally
    # correlated, drawn per episode), full in free space and fading out within `contact_distance` of the
    # target, so the approach varies while the contact stays precise. 0 = off (the default).
    path_std: float = 0.0  # metres: the offset's stationary std per axis
    path_tau: float = 15.0  # control steps: its correlation time
    contact_distance: float = 0.05  # metres from the target where the offset has faded to 0

    def __post_init__(self) -> None:
        for name in ("action_std", "waypoint_jitter", "path_std", "contact_distance"):
            if getattr(self, name) < 0:
                raise ValueError(f"collect.noise.{name} must be >= 0, got {getattr(self, name)}")
        if self.path_tau <= 0:
            raise ValueError(f"collect.noise.path_tau must be > 0 control steps, got {self.path_tau}")


class ScriptedExpert(ABC):
    """Drives the arm through task phases from simulator object poses. `env` is a robosuite env."""

    position_gain = 1.0  # input per POS_SCALE of remaining distance; more closes in faster on a stiff arm

    def __init__(self, rng: np.random.Generator, noise: ExpertNoise | None = None) -> None:
        self.rng = rng
        self.noise = noise or ExpertNoise()
        self.speed = 1.0

    def reset(self, env, obs: dict) -> None:
        lo, hi = self.noise.speed_range
        self.speed = float(self.rng.uniform(lo, hi))
        self.plan(env, obs)
        if self.noise.path_std > 0:  # drawn only when on: the default experts' draws stay as they were
            self.path_offset = self.rng.normal(0.0, self.noise.path_std, 3)  # from the stationary law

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

    def wobble(self, eef_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        """This step's path offset: the OU process advanced one step, faded near the target."""
        n = self.noise
        decay = math.exp(-1.0 / n.path_tau)
        self.path_offset = decay * self.path_offset + math.sqrt(1 - decay**2) * self.rng.normal(
            0.0, n.path_std, 3
        )
        distance = float(np.linalg.norm(np.asarray(target) - np.asarray(eef_pos)))
        fade = min(1.0, distance / n.contact_distance) if n.contact_distance > 0 else 1.0
        return fade * self.path_offset

    def move_towards(self, eef_pos: np.ndarray, target: np.ndarray, gripper: float, rot=None) -> np.ndarray:
        if self.noise.path_std > 0:
            target = np.asarray(target) + self.wobble(eef_pos, target)
        delta = self.position_gain * (np.asarray(target) - np.asarray(eef_pos)) / POS_SCALE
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
