"""PickPlace (one object): grasp it from above in bin 1, carry it over the walls, drop it in its bin-2 cell.

robosuite counts an object as placed when it lies inside its quarter of bin 2 (below the walls' top)
and the gripper is more than ~4.3 cm from it, so the expert lets go low and then backs off upwards.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, register_expert
from vla.data.experts.geometry import gripper_yaw, nearest_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert

BIN_FLOOR_Z = 0.82  # top of both bins' floors
WALL_TOP_Z = 0.90  # top of the bins' walls and dividers
WALL_HALF = 0.01  # half thickness of the walls and dividers
MAX_REACH = 0.80  # m, horizontal from the Panda's base, with the fingers pointing down


class PickPlaceExpert(PhasedExpert):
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
    descend_timeout = 50

    def plan(self, env, obs: dict) -> None:
        self.begin("hover")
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

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.1

    def grasp_reached(self, obs: dict, eef: np.ndarray, grasp: np.ndarray) -> bool:
        """At the edge of its reach the arm may stop short of the grasp point: close if the fingers surround it."""
        obj = obs[f"{self.name}_pos"]
        low_enough = self.steps_in_phase > 20 and eef[2] < obj[2] + 0.025
        return within(eef, grasp, 0.012) or (low_enough and np.linalg.norm((grasp - eef)[:2]) < 0.015)

    def step(self, env, obs: dict) -> np.ndarray:
        eef, obj = obs["robot0_eef_pos"], obs[f"{self.name}_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        if self.phase in GRASP_PHASES:
            return self.grasp_step(env, obs, eef, obj, obj + np.array([0.0, 0.0, self.grasp_depth]), rot)
        hold = eef - obj  # where the eef sits relative to the object it carries
        lifted = obj[2] > BIN_FLOOR_Z + self.half_height + 0.015
        if self.phase in ("lift", "via", "over", "lower") and not lifted and eef[2] > obj[2] + 0.05:
            return self.start_over(env, obs, eef, rot)  # the object slipped out: start from where it lies
        carry_z = WALL_TOP_Z + self.half_height + self.clearance + hold[2]
        over = np.append(self.goal + hold[:2], carry_z)
        if self.phase == "lift":
            action = self.rise(eef, carry_z, rot, margin=0.03, then="via")
            if self.phase == "via":  # the via point lies on the way from here
                self.start = eef.copy()
            return action
        if self.phase == "via":
            via = self.start + self.via_frac * (over - self.start)
            via[:2] += self.via_shift
            return self.go(eef, via, CLOSE, rot, until=within(eef, via, 0.04), then="over")
        if self.phase == "over":
            there = within(eef, over, 0.02) or (self.steps_in_phase > 30 and within(eef, over, 0.04))
            return self.go(eef, over, CLOSE, rot, until=there, then="lower")
        if self.phase == "lower":
            target = np.append(over[:2], BIN_FLOOR_Z + self.half_height + self.release_gap + hold[2])
            near_floor = obj[2] < BIN_FLOOR_Z + self.half_height + self.release_gap + 0.005
            # let go anyway when stuck (on a divider's edge, at the reach limit): it is over the cell
            stuck = (near_floor and self.steps_in_phase > 10) or self.steps_in_phase > 50
            return self.go(eef, target, CLOSE, rot, until=within(eef, target, 0.01) or stuck, then="release")
        return self.release_step(eef, rot)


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
