"""Lift: hover over the cube (random height and offset), descend, close, lift."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN, ScriptedExpert, register_expert


@register_expert("Lift")
class LiftExpert(ScriptedExpert):
    def plan(self, env, obs: dict) -> None:
        self.phase = "hover"
        self.hover_height = float(self.rng.uniform(0.05, 0.12))
        self.hover_offset = self.jitter()
        self.hover_offset[2] = 0.0
        self.grasp_depth = float(self.rng.uniform(-0.01, 0.005))
        self.close_steps = 8 + self.pause()
        self.lift_height = float(self.rng.uniform(0.15, 0.22))
        self.counter = 0

    def act(self, env, obs: dict) -> np.ndarray:
        eef, cube = obs["robot0_eef_pos"], obs["cube_pos"]
        if self.phase == "hover":
            target = cube + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
            if np.linalg.norm(target - eef) < 0.015:
                self.phase = "descend"
            return self.move_towards(eef, target, OPEN)
        if self.phase == "descend":
            target = cube + np.array([0.0, 0.0, self.grasp_depth])
            if np.linalg.norm(target - eef) < 0.01:
                self.phase, self.counter = "close", 0
            return self.move_towards(eef, target, OPEN)
        if self.phase == "close":
            self.counter += 1
            if self.counter >= self.close_steps:
                self.phase = "lift"
            return self.move_towards(eef, eef, CLOSE)
        target = np.array([eef[0], eef[1], cube[2] + self.lift_height])
        return self.move_towards(eef, target, CLOSE)
