"""Lift: hover over the cube (random height and offset), descend, close, lift."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import register_expert
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert


@register_expert("Lift")
class LiftExpert(PhasedExpert):
    """hover -> descend -> close -> lift; no rotation input, the wrist keeps its starting yaw."""

    hover_tolerance = 0.015
    descend_timeout = None  # a lone cube on the table: nothing for a finger to catch on

    def plan(self, env, obs: dict) -> None:
        self.begin("hover")
        self.hover_height = float(self.rng.uniform(0.05, 0.12))
        self.hover_offset = self.jitter()
        self.hover_offset[2] = 0.0
        self.grasp_depth = float(self.rng.uniform(-0.01, 0.005))
        self.close_steps = 8 + self.pause()
        self.lift_height = float(self.rng.uniform(0.15, 0.22))

    def step(self, env, obs: dict) -> np.ndarray:
        eef, cube = obs["robot0_eef_pos"], obs["cube_pos"]
        if self.phase in GRASP_PHASES:
            grasp = cube + np.array([0.0, 0.0, self.grasp_depth])
            return self.grasp_step(env, obs, eef, cube, grasp, None)
        return self.rise(eef, cube[2] + self.lift_height, None)
