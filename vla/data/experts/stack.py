"""Stack: grasp the red cube with the fingers square to its faces, carry it over the green cube, let go."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, register_expert
from vla.data.experts.geometry import (
    gripper_yaw,
    nearest_yaw,
    quat_yaw,
    rotate_towards,
    top_down,
    within,
    yaw_error,
)
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert

CUBE_A_HALF, CUBE_B_HALF = 0.02, 0.025


@register_expert("Stack")
class StackExpert(PhasedExpert):
    """hover -> descend -> close -> lift -> carry -> lower -> release -> retreat; retries a missed grasp.

    Random per episode: hover height and offset, wrist angle off the cube's faces, grasp depth, carry
    height, release height, pauses. The cube is symmetric, so the expert turns the wrist the short
    way to the nearest face pair: the yaw differs from one episode to the next as the cube's does.
    """

    def plan(self, env, obs: dict) -> None:
        self.begin("hover")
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

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.1

    def step(self, env, obs: dict) -> np.ndarray:
        eef, cube_a, cube_b = obs["robot0_eef_pos"], obs["cubeA_pos"], obs["cubeB_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        if self.phase in GRASP_PHASES:
            grasp = cube_a + np.array([0.0, 0.0, self.grasp_depth])
            return self.grasp_step(env, obs, eef, cube_a, grasp, rot)
        # from here on the cube should hang in the fingers; `hold` is where the eef sits relative to it
        hold = eef - cube_a
        dropped = cube_a[2] < env.table_offset[2] + CUBE_A_HALF + 0.01 and eef[2] > cube_a[2] + 0.04
        if dropped:  # missed the grasp, or it slipped: start over
            return self.start_over(env, obs, eef, rot)
        b_top = cube_b[2] + CUBE_B_HALF
        carry_z = b_top + CUBE_A_HALF + self.carry_height + hold[2]
        above_b = np.append(cube_b[:2] + self.place_offset + hold[:2], carry_z)
        if self.phase == "lift":
            return self.rise(eef, carry_z, rot, margin=0.02, then="carry")
        if self.phase == "carry":
            return self.go(eef, above_b, CLOSE, rot, until=within(eef, above_b, 0.015), then="lower")
        if self.phase == "lower":
            target = above_b - np.array([0.0, 0.0, self.carry_height - self.release_gap])
            return self.go(eef, target, CLOSE, rot, until=within(eef, target, 0.008), then="release")
        return self.release_step(eef, rot)
