"""PickPlace (one object): grasp it from above in bin 1, carry it over the walls, drop it in its bin-2 cell.

robosuite counts an object as placed when it lies inside its quarter of bin 2 (below the walls' top)
and the gripper is more than ~4.3 cm from it, so the expert lets go low and then backs off upwards.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN, ScriptedExpert, register_expert
from vla.data.experts.stack import gripper_yaw, nearest_yaw, rotate_towards, top_down

BIN_FLOOR_Z = 0.82  # top of both bins' floors
WALL_TOP_Z = 0.90  # top of the bins' walls and dividers
WALL_HALF = 0.01  # half thickness of the walls and dividers
MAX_REACH = 0.80  # m, horizontal from the Panda's base, with the fingers pointing down


class PickPlaceExpert(ScriptedExpert):
    """hover -> descend -> close -> lift -> via -> over the cell -> lower -> release -> retreat.

    Random per episode: hover height and offset, wrist yaw, grasp depth, carry clearance, a via point
    between the bins (the path arcs differently every time), the drop spot inside the cell, pauses.
    A missed or dropped grasp sends the expert back to the hover phase with a fresh plan.
    """

    name = ""  # robosuite's object name, the prefix of its obs keys
    half_height = 0.04  # of the object standing on a floor
    radius = 0.035  # horizontal, for keeping clear of the walls
    yaw_period: float | None = None  # symmetry of a good grasp about z; None: any yaw (round objects)
    yaw_spread = 0.5  # rad: how far from the object's (or the wrist's) yaw the fingers may close

    def plan(self, env, obs: dict) -> None:
        self.phase, self.counter = "hover", 0
        self.hover_height = float(self.rng.uniform(0.06, 0.14))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.grasp_depth = float(self.rng.uniform(-0.01, 0.01))
        self.close_steps = 8 + self.pause()
        self.clearance = float(self.rng.uniform(0.04, 0.12))  # object bottom above the walls
        self.via_frac = float(self.rng.uniform(0.3, 0.7))  # where between the bins the via point lies
        self.via_shift = self.rng.normal(0.0, 0.04, 2)
        self.release_gap = float(self.rng.uniform(0.005, 0.03))  # object bottom above the floor
        self.release_steps = 5 + self.pause()
        offset = float(self.rng.uniform(-self.yaw_spread, self.yaw_spread))
        current = gripper_yaw(env)
        if self.yaw_period is None:
            self.yaw = current + offset
        else:  # MuJoCo frames a mesh geom on its principal axes: its x is the short side here
            geom_x = env.sim.data.geom_xmat[env.obj_geom_id[self.name][0]].reshape(3, 3)[:, 0]
            self.yaw = nearest_yaw(current, np.arctan2(geom_x[1], geom_x[0]) + offset, self.yaw_period)
        self.goal = self.drop_point(env)

    def drop_point(self, env) -> np.ndarray:
        """A random point of the object's cell, clear of its walls and within the arm's top-down reach.

        The can's cell is the one farthest from the Panda's base: only its nearest corner is in reach.
        """
        centre = np.array(env.target_bin_placements[env.object_id][:2])
        half = np.array(env.bin_size[:2]) / 4 - (WALL_HALF + self.radius)
        base = np.array(env.robots[0].base_pos[:2])
        for _ in range(100):
            point = centre + self.rng.uniform(-half, half)
            if np.linalg.norm(point - base) < MAX_REACH:
                return point
        corners = centre + half * np.array([[-1, -1], [-1, 1], [1, -1], [1, 1]])
        return corners[np.argmin(np.linalg.norm(corners - base, axis=1))]

    def act(self, env, obs: dict) -> np.ndarray:
        eef, obj = obs["robot0_eef_pos"], obs[f"{self.name}_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        if self.phase == "hover":
            target = obj + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
            aligned = abs(nearest_yaw(gripper_yaw(env), self.yaw, np.pi) - gripper_yaw(env)) < 0.1
            if np.linalg.norm(target - eef) < 0.02 and aligned:
                self.phase, self.counter = "descend", 0
            return self.move_towards(eef, target, OPEN, rot)
        if self.phase == "descend":
            target = obj + np.array([0.0, 0.0, self.grasp_depth])
            self.counter += 1
            # at the edge of its reach the arm may stop short of the target: close if the fingers surround it
            low_enough = self.counter > 20 and eef[2] < obj[2] + 0.025
            if np.linalg.norm(target - eef) < 0.012 or (
                low_enough and np.linalg.norm((target - eef)[:2]) < 0.015
            ):
                self.phase, self.counter = "close", 0
            elif self.counter > 50:
                self.plan(env, obs)
            return self.move_towards(eef, target, OPEN, rot)
        if self.phase == "close":
            self.counter += 1
            if self.counter >= self.close_steps:
                self.phase = "lift"
            return self.move_towards(eef, eef, CLOSE, rot)
        hold = eef - obj  # where the eef sits relative to the object it carries
        lifted = obj[2] > BIN_FLOOR_Z + self.half_height + 0.015
        if self.phase in ("lift", "via", "over", "lower") and not lifted and eef[2] > obj[2] + 0.05:
            self.plan(env, obs)  # the object slipped out: start over from wherever it lies
            return self.move_towards(eef, eef + np.array([0.0, 0.0, 0.05]), OPEN, rot)
        carry_z = WALL_TOP_Z + self.half_height + self.clearance + hold[2]
        over = np.append(self.goal + hold[:2], carry_z)
        if self.phase == "lift":
            if eef[2] > carry_z - 0.03:
                self.start = eef.copy()
                self.phase = "via"
            return self.move_towards(eef, np.array([eef[0], eef[1], carry_z]), CLOSE, rot)
        if self.phase == "via":
            via = self.start + self.via_frac * (over - self.start)
            via[:2] += self.via_shift
            if np.linalg.norm(via - eef) < 0.04:
                self.phase, self.counter = "over", 0
            return self.move_towards(eef, via, CLOSE, rot)
        if self.phase == "over":
            self.counter += 1
            if np.linalg.norm(over - eef) < 0.02 or (self.counter > 30 and np.linalg.norm(over - eef) < 0.04):
                self.phase, self.counter = "lower", 0
            return self.move_towards(eef, over, CLOSE, rot)
        if self.phase == "lower":
            target = np.append(over[:2], BIN_FLOOR_Z + self.half_height + self.release_gap + hold[2])
            self.counter += 1
            near_floor = obj[2] < BIN_FLOOR_Z + self.half_height + self.release_gap + 0.005
            # let go anyway when stuck (on a divider's edge, at the reach limit): it is over the cell
            if np.linalg.norm(target - eef) < 0.01 or (near_floor and self.counter > 10) or self.counter > 50:
                self.phase, self.counter = "release", 0
            return self.move_towards(eef, target, CLOSE, rot)
        if self.phase == "release":
            self.counter += 1
            if self.counter >= self.release_steps:
                self.phase = "retreat"
            return self.move_towards(eef, eef, OPEN, rot)
        return self.move_towards(eef, eef + np.array([0.0, 0.0, 0.05]), OPEN, rot)


@register_expert("PickPlaceCan")
class PickPlaceCanExpert(PickPlaceExpert):
    name = "Can"
    half_height = 0.04


@register_expert("PickPlaceBread")
class PickPlaceBreadExpert(PickPlaceExpert):
    """The loaf is 4 x 4.8 x 5 cm: close across its 4 cm side (its mesh geom's x axis), a firmer hold."""

    name = "Bread"
    half_height = 0.025
    radius = 0.03
    yaw_period = np.pi
    yaw_spread = 0.2
