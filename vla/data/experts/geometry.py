"""Gripper and object poses the experts steer by: yaws, top-down targets, OSC rotation inputs.

The grip site's x axis is the fingers' closing axis, so "gripper yaw" is the direction the fingers
close along; a top-down grasp is fully set by that one angle.
"""

from __future__ import annotations

import numpy as np
from robosuite.utils import transform_utils as T

from vla.data.experts.base import ROT_SCALE


def eef_rotation(env) -> np.ndarray:
    """World rotation of the grip site. Its x axis is the fingers' closing axis, its z axis points out."""
    robot = env.robots[0]
    return env.sim.data.site_xmat[robot.eef_site_id[robot.arms[0]]].reshape(3, 3).copy()


def gripper_yaw(env) -> float:
    """Yaw of the closing axis in the world xy plane."""
    rot = eef_rotation(env)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def quat_yaw(quat_xyzw: np.ndarray) -> float:
    """Yaw of a body whose quaternion (robosuite order: x, y, z, w) is mostly a rotation about z."""
    x, y, z, w = quat_xyzw
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def nearest_yaw(current: float, target: float, period: float) -> float:
    """The yaw equal to `target` modulo `period` that is closest to `current` (least wrist rotation)."""
    return current + (target - current + period / 2) % period - period / 2


def yaw_error(env, yaw: float, period: float = np.pi) -> float:
    """How far the closing axis is from `yaw`; two-finger grips are symmetric under half a turn."""
    current = gripper_yaw(env)
    return abs(nearest_yaw(current, yaw, period) - current)


def top_down(yaw: float) -> np.ndarray:
    """Fingers pointing straight down, closing along the world direction `yaw`."""
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([x, np.cross(z, x), z])


def rotate_towards(env, target_rot: np.ndarray, speed: float = 1.0) -> np.ndarray:
    """OSC rotation input (world axis-angle, 0.5 rad per unit) that turns the grip site towards `target_rot`."""
    err = T.quat2axisangle(T.mat2quat(target_rot @ eef_rotation(env).T)) / ROT_SCALE
    norm = np.linalg.norm(err)
    return err * min(1.0, speed / norm) if norm > 1e-9 else err


def within(point: np.ndarray, target: np.ndarray, tolerance: float) -> bool:
    """Whether `point` is less than `tolerance` (metres) from `target`: a phase's usual exit test."""
    return bool(np.linalg.norm(target - point) < tolerance)
