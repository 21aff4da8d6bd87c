"""How the LIBERO-10 skills turn the wrist: the angle to a target grip, the nearer of a pitched grip's
two twins, and the way round that keeps the Panda's last joint off its stops."""

from __future__ import annotations

import numpy as np

from vla.data.experts.geometry import eef_rotation, gripper_yaw
from vla.data.experts.libero_long_geometry import pointing, wrap


def rotation_error(env, target: np.ndarray) -> float:
    """Angle (rad) between the grip site's orientation and `target`."""
    delta = target @ eef_rotation(env).T
    return float(np.arccos(np.clip((np.trace(delta) - 1) / 2, -1.0, 1.0)))


def nearer_pitched(env, yaw: float, pitch: float) -> tuple[float, float]:
    """Of the two grips that point the fingers the same way, (yaw, pitch) and (yaw + pi, -pitch) (the hand
    turned a half-turn about its fingers), the one nearer the hand's orientation now."""
    twins = [(yaw, pitch), (yaw + np.pi, -pitch)]
    return min(twins, key=lambda t: rotation_error(env, pointing(*t)))


WRIST_LIMIT = 2.75  # rad: the Panda's last joint stops at +-2.897; a turn keeps short of it


def turning_yaw(env, target: float, step: float = 0.5) -> float:
    """The next yaw on the way to `target` (exact, not modulo pi: a pitched hand has a front), turning the way
    that keeps the last joint off its stops (a top-down turn moves it by about minus the yaw change)."""
    current = gripper_yaw(env)
    wrist = float(env.robots[0]._joint_positions[-1])
    short = wrap(target - current)
    ways = [short, short - 2 * np.pi * np.sign(short)]
    fine = [d for d in ways if abs(wrist - d) < WRIST_LIMIT] or [min(ways, key=lambda d: abs(wrist - d))]
    delta = min(fine, key=abs)
    return current + float(np.clip(delta, -step, step))
