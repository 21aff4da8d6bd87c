"""Stack: grasp the red cube with the fingers square to its faces, carry it over the green cube, let go.

Also home of the orientation helpers that the other experts share (gripper yaw, top-down targets):
they belong in base.py and live here only until that file can take them.
"""

from __future__ import annotations

import numpy as np
from robosuite.utils import transform_utils as T

from vla.data.experts.base import CLOSE, OPEN, ROT_SCALE, ScriptedExpert, register_expert

CUBE_A_HALF, CUBE_B_HALF = 0.02, 0.025


# orientation helpers ---------------------------------------------------------------------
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


@register_expert("Stack")
class StackExpert(ScriptedExpert):
    """hover -> descend -> close -> lift -> carry -> lower -> release -> retreat; retries a missed grasp.

    Random per episode: hover height and offset, wrist angle off the cube's faces, grasp depth, carry
    height, release height, pauses. The cube is symmetric, so the expert turns the wrist the short
    way to the nearest face pair: the yaw differs from one episode to the next as the cube's does.
    """

    def plan(self, env, obs: dict) -> None:
        self.phase, self.counter = "hover", 0
        self.hover_height = float(self.rng.uniform(0.05, 0.12))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.yaw_offset = float(self.rng.uniform(-0.25, 0.25))
        self.grasp_depth = float(self.rng.uniform(-0.008, 0.004))
        self.close_steps = 8 + self.pause()
        self.carry_height = float(self.rng.uniform(0.05, 0.12))  # cube bottom above cubeB's top
        self.release_gap = float(self.rng.uniform(0.003, 0.015))
        self.release_steps = 6 + self.pause()
        self.place_offset = self.jitter(2) * 0.5
        self.yaw = self.grasp_yaw(env, obs)

    def grasp_yaw(self, env, obs: dict) -> float:
        """The face pair nearest the wrist's yaw; when the cubes are close, the pair facing away from cubeB.

        An open finger reaches 4-5 cm from the cube's centre: closing towards a near cubeB lands it on top.
        """
        current = gripper_yaw(env)
        yaw = nearest_yaw(current, quat_yaw(obs["cubeA_quat"]) + self.yaw_offset, np.pi / 2)
        to_b = obs["cubeB_pos"][:2] - obs["cubeA_pos"][:2]
        closing = np.array([np.cos(yaw), np.sin(yaw)])
        if np.linalg.norm(to_b) < 0.11 and abs(closing @ to_b) > np.linalg.norm(to_b) * np.cos(np.pi / 4):
            yaw += np.pi / 2
        return nearest_yaw(current, yaw, np.pi)

    def act(self, env, obs: dict) -> np.ndarray:
        eef, cube_a, cube_b = obs["robot0_eef_pos"], obs["cubeA_pos"], obs["cubeB_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        b_top = cube_b[2] + CUBE_B_HALF
        if self.phase == "hover":
            target = cube_a + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
            aligned = abs(nearest_yaw(gripper_yaw(env), self.yaw, np.pi) - gripper_yaw(env)) < 0.1
            if np.linalg.norm(target - eef) < 0.02 and aligned:
                self.phase, self.counter = "descend", 0
            return self.move_towards(eef, target, OPEN, rot)
        if self.phase == "descend":
            target = cube_a + np.array([0.0, 0.0, self.grasp_depth])
            self.counter += 1
            if np.linalg.norm(target - eef) < 0.01:
                self.phase, self.counter = "close", 0
            elif self.counter > 40:  # blocked (a finger on cubeB): back up and start over
                self.plan(env, obs)
            return self.move_towards(eef, target, OPEN, rot)
        if self.phase == "close":
            self.counter += 1
            if self.counter >= self.close_steps:
                self.phase = "lift"
            return self.move_towards(eef, eef, CLOSE, rot)
        # from here on the cube should hang in the fingers; `hold` is where the eef sits relative to it
        hold = eef - cube_a
        dropped = cube_a[2] < env.table_offset[2] + CUBE_A_HALF + 0.01 and eef[2] > cube_a[2] + 0.04
        if dropped:  # missed the grasp, or it slipped: start over
            self.plan(env, obs)
            return self.move_towards(eef, eef + np.array([0.0, 0.0, 0.05]), OPEN, rot)
        carry_z = b_top + CUBE_A_HALF + self.carry_height + hold[2]
        above_b = np.append(cube_b[:2] + self.place_offset + hold[:2], carry_z)
        if self.phase == "lift":
            target = np.array([eef[0], eef[1], carry_z])
            if eef[2] > carry_z - 0.02:
                self.phase = "carry"
            return self.move_towards(eef, target, CLOSE, rot)
        if self.phase == "carry":
            if np.linalg.norm(above_b - eef) < 0.015:
                self.phase = "lower"
            return self.move_towards(eef, above_b, CLOSE, rot)
        if self.phase == "lower":
            target = above_b - np.array([0.0, 0.0, self.carry_height - self.release_gap])
            if np.linalg.norm(target - eef) < 0.008:
                self.phase, self.counter = "release", 0
            return self.move_towards(eef, target, CLOSE, rot)
        if self.phase == "release":
            self.counter += 1
            if self.counter >= self.release_steps:
                self.phase = "retreat"
            return self.move_towards(eef, eef, OPEN, rot)
        return self.move_towards(eef, eef + np.array([0.0, 0.0, 0.05]), OPEN, rot)
