"""Pick-and-place for LIBERO-Goal: a bowl by its rim, a tall object by its top, anything else across
its narrow side, the grasp chosen so the hand clears the scene; and `can_grasp`, whether any grasp from
above is free (the task expert sets an object aside first where none is)."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import nearest_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.libero import narrow_yaw, wrist_safe_yaw
from vla.data.experts.libero_goal_hand import hand_hits, upright_yaw, way_down
from vla.data.experts.libero_goal_paths import height_under
from vla.data.experts.libero_goal_places import Place
from vla.data.experts.libero_goal_scene import (
    grasp_point_drift,
    in_object_frame,
    instance_box,
    instance_geoms,
    joined,
    position,
    scene_boxes,
)
from vla.data.experts.libero_goal_skill import PRE_CLOSE, Skill
from vla.data.experts.phases import GRASP_PHASES

GRIPPER_OPENING = 0.075  # m: the widest object the Panda's fingers close across, with a margin


def can_grasp(env, target: str, extra) -> bool:
    """Whether some grasp from above (a bowl's rim round its side facing the robot, or any yaw) leaves the
    hand clear of the scene and of `extra` boxes (things that will be there, such as an opened drawer)."""
    boxes = joined(scene_boxes(env, exclude=(target,)), extra)
    centre = position(env, target)
    low, high = instance_box(env, target)
    width = float(min(high[:2] - low[:2]))
    base = np.asarray(env.robots[0].base_pos[:2])
    towards = float(np.arctan2(*(base - centre[:2])[::-1]))
    for angle in towards + np.linspace(-1.5, 1.5, 11):
        if width > GRIPPER_OPENING:
            rim = (0.5 * width - PickPlace.rim_inset) * np.array([np.cos(angle), np.sin(angle)])
            grasp = np.append(centre[:2] + rim, high[2] - 0.02)
        else:
            grasp = np.append(centre[:2], high[2] - 0.02)
        if not any(hand_hits(boxes, pose, top_down(angle)) for pose in way_down(grasp)):
            return True
    return False


class PickPlace(Skill):
    """transit -> hover -> descend -> close -> lift -> over (the place) -> lower -> release -> retreat."""

    hover_tolerance = 0.02
    descend_timeout = 40
    rim_inset = 0.012  # bowl: how far inside the rim's outer edge the fingers close
    clearance = (0.02, 0.05)  # m the object's bottom clears everything on the way by
    top_grasp = 0.022  # tall object: the grip site this far below its top (the hand clears the top)
    slip_tolerance = 0.04  # m the grip may move on the object before it counts as slipped
    rim_pre_close = 0.04  # m from a rim grasp where the fingers start closing: each has 3.4 cm to go to a
    # bowl's thin wall, so they may start a few steps sooner than round a thick item (`PRE_CLOSE`)

    def __init__(
        self,
        rng,
        noise,
        target: str,
        place: Place,
        gap: float = 0.005,
        clearance: tuple[float, float] | None = None,
    ) -> None:
        super().__init__(rng, noise)
        self.target, self.place, self.gap = target, place, gap  # gap: the drop above the support
        if clearance is not None:  # a short move over the same surface: barely lifted
            self.clearance = clearance

    def draw(self, env, obs: dict) -> None:
        low, high = instance_box(env, self.target)
        centre = position(env, self.target)
        width = high[:2] - low[:2]
        self.footprint = 0.5 * float(max(width))
        self.begin("transit")
        self.hover_height = float(self.rng.uniform(0.04, 0.09))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 3 + min(self.pause(), 3)
        self.lift_clearance = float(self.rng.uniform(*self.clearance))
        self.retreat_height = float(self.rng.uniform(0.03, 0.06))
        height = float(high[2] - low[2])
        self.place.draw(env, self.rng, self.footprint, self.target)
        grasps = self.rim_grasps(env, centre, high) if float(min(width)) > GRIPPER_OPENING else None
        self.pre_close = PRE_CLOSE if grasps is None else self.rim_pre_close
        if grasps is None:
            grasps = self.top_grasps(env, centre, high, height > 2.0 * float(max(width)), height)
        self.grasp_offset, self.yaw = self.clear_grasp(env, centre, low, grasps)

    def rim_grasps(self, env, centre: np.ndarray, high: np.ndarray) -> list[tuple[np.ndarray, float]]:
        """A bowl: the fingers close across its wall at a point of the rim on the robot's half, the points
        needing the least wrist turn first (a random amount of the turn counted, so the choice varies)."""
        low, _ = instance_box(env, self.target)
        radius = 0.5 * float(min(high[:2] - low[:2]))
        base = np.asarray(env.robots[0].base_pos[:2])
        towards = float(np.arctan2(*(base - centre[:2])[::-1]))
        current = upright_yaw(env)
        angles = towards + np.linspace(-1.5, 1.5, 13) + self.rng.uniform(-0.1, 0.1, 13)
        turns = np.abs([nearest_yaw(current, a, np.pi) - current for a in angles])
        order = np.argsort(turns + self.rng.uniform(0.0, 0.6, len(angles)))
        grasps = []
        for angle in angles[order]:
            rim = (radius - self.rim_inset) * np.array([np.cos(angle), np.sin(angle)])
            grasps.append((np.append(rim, high[2] - centre[2] - 0.02), float(angle)))
        return grasps

    def top_grasps(
        self, env, centre: np.ndarray, high: np.ndarray, tall: bool, height: float
    ) -> list[tuple[np.ndarray, float]]:
        """From above: a tall object (a bottle) just under its top, anything else across its narrow side
        near its top; a round one at any yaw (the current one about first, then farther round)."""
        depth = self.top_grasp if tall else min(0.03, 0.4 * height)
        offset = np.array([0.0, 0.0, high[2] - centre[2] - depth])
        narrow = narrow_yaw(env.sim, instance_geoms(env, self.target))
        first = (upright_yaw(env) if narrow is None else narrow) + float(self.rng.uniform(-0.25, 0.25))
        turns = [0.0] if narrow is not None else sorted(np.linspace(-1.5, 1.5, 7), key=abs)
        return [(offset, first + turn) for turn in turns]

    def clear_grasp(
        self, env, centre: np.ndarray, low: np.ndarray, grasps: list[tuple[np.ndarray, float]]
    ) -> tuple[np.ndarray, float]:
        """The first grasp (offset from the object's reference point, yaw of the closing axis) whose hand
        clears the scene over the object, at the grasp and where it lets go; else the first."""
        boxes = scene_boxes(env, exclude=(self.target,))
        goal = self.place.point(env)
        rest = height_under(boxes, goal - 0.015, goal + 0.015) + self.gap
        current = upright_yaw(env)
        chosen = []
        for offset, yaw in grasps:
            yaw = wrist_safe_yaw(env, current, yaw)
            rot = top_down(yaw)
            grasp = centre + offset
            place = np.append(goal + offset[:2], rest + grasp[2] - low[2])
            poses = [*way_down(grasp), *way_down(place, 0.06)]
            chosen.append((offset, yaw))
            if not any(hand_hits(boxes, pose, rot) for pose in poses):
                return offset, yaw
        return chosen[0]

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.1

    def grasp_reached(self, obs: dict, eef: np.ndarray, grasp: np.ndarray) -> bool:
        """A fingertip resting on the rim or the item stops the descent short: close if the fingers are
        around the grasp point all the same."""
        low_enough = self.steps_in_phase > 12 and eef[2] < grasp[2] + 0.02
        return within(eef, grasp, 0.01) or (low_enough and np.linalg.norm((grasp - eef)[:2]) < 0.012)

    def grasped(self) -> None:
        self.hold_local = None  # taken on the first carried step, from where the fingers closed

    def grip_rotation(self) -> np.ndarray:
        """The grip's rotation in this phase: fingers down, closing at the grasp's yaw."""
        return top_down(self.yaw)

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        rot = rotate_towards(env, self.grip_rotation(), self.speed)
        obj = position(env, self.target)
        if self.phase == "transit":
            hover = obj + self.grasp_offset + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
            return self.transit(env, eef, hover, OPEN, rot, then="hover", exclude=(self.target,))
        if self.phase in GRASP_PHASES:
            grasp = obj + self.grasp_offset
            descending = self.phase == "descend"
            action = self.grasp_step(env, obs, eef, grasp, grasp, rot)
            if descending and within(eef, grasp, self.pre_close):
                action[6] = CLOSE  # the fingers start closing on the last centimetres, as a person's do
            return action
        if self.phase in ("release", "retreat"):
            return self.let_go(eef, rot)
        if self.hold_local is None:
            self.hold_local = in_object_frame(env, self.target, eef)
        if grasp_point_drift(env, self.target, eef, self.hold_local) > self.slip_tolerance:
            return self.start_over(env, obs, eef, rot)  # it slipped out of the fingers or never came
        low, _ = instance_box(env, self.target)
        hang = eef[2] - low[2]  # the grip site above the object's bottom
        hold = eef[:2] - obj[:2]
        goal = self.place.point(env)
        if self.phase == "lift" and self.steps_in_phase == 1:
            self.plan_carry(env, obj, goal)
        self.carry_z = self.carry_bottom + hang  # as it hangs now: a bowl held by its rim may tip
        if self.phase == "lift":  # straight up until the bottom clears what is round where it stood
            cleared = float(low[2]) > self.way_tops[: self.lookahead].max() + self.gating()
            up = np.array([eef[0], eef[1], max(self.carry_z, eef[2])])
            return self.go(eef, up, CLOSE, rot, until=cleared, then="over")
        over = np.append(goal + hold, self.carry_z)
        if self.phase == "over":  # on towards the goal, up to the carry height, never ahead of the rise
            there = within(eef[:2], over[:2], 0.012) or (self.steps_in_phase > 40 and within(eef, over, 0.03))
            if there:
                self.rest = self.rest_height(env, goal)
                self.lowest = np.inf
            ahead = np.append(self.cleared_point(float(low[2])) + hold, self.carry_z)
            return self.go(eef, over if there else ahead, CLOSE, rot, until=there, then="lower")
        # lower until the bottom reaches the support, or stops going down (it rests on something)
        stalled = self.steps_in_phase > 8 and low[2] > self.lowest - 0.001
        if self.steps_in_phase % 4 == 0:
            self.lowest = min(self.lowest, float(low[2]))
        target = np.append(over[:2], eef[2] - (low[2] - self.rest) - 0.01)  # aimed past: no crawl at the end
        arrived = low[2] < self.rest + 0.005 or stalled or self.steps_in_phase > 60
        return self.go(eef, target, CLOSE, rot, until=arrived, then="release")

    lookahead = 4  # way points (1 cm apart) the carried bottom must clear before it moves over them
    least_clearance = 0.015  # m (at most)

    def plan_carry(self, env, obj: np.ndarray, goal: np.ndarray) -> None:
        """The straight way to the goal in 1 cm steps, the highest top under the object's footprint at each,
        and the height its bottom is carried at: the highest of them plus the drawn clearance."""
        boxes = scene_boxes(env, exclude=(self.target,))
        steps = max(2, int(np.ceil(np.linalg.norm(goal - obj[:2]) / 0.01)) + 1)
        self.way = np.linspace(obj[:2], goal, steps)
        half = self.footprint + 0.005  # the carry is rigid and straight: a few millimetres aside suffice
        self.way_tops = np.array([height_under(boxes, p - half, p + half) for p in self.way])
        self.carry_bottom = float(self.way_tops.max()) + self.lift_clearance

    def gating(self) -> float:
        """How far above what lies ahead the bottom must be before moving over it: `least_clearance`,
        less for a carry that is barely lifted (half its clearance: the rise is still under way)."""
        return min(self.least_clearance, 0.5 * self.lift_clearance)

    def cleared_point(self, bottom: float) -> np.ndarray:
        """The farthest way point the bottom may move over now: everything up to `lookahead` points past it
        lies `least_clearance` below the bottom."""
        blocked = np.flatnonzero(self.way_tops + self.gating() >= bottom)
        if len(blocked) == 0:
            return self.way[-1]
        return self.way[max(0, int(blocked[0]) - self.lookahead)]

    def rest_height(self, env, goal: np.ndarray) -> float:
        """The height the object's bottom is lowered to over `goal`: the support's top there, plus the gap."""
        boxes = scene_boxes(env, exclude=(self.target,))
        return height_under(boxes, goal - 0.015, goal + 0.015) + self.gap

    def let_go(self, eef: np.ndarray, rot: np.ndarray) -> np.ndarray:
        if self.phase == "release":
            if self.steps_in_phase == 1:
                self.release_z = float(eef[2])
            return self.hold(eef, OPEN, rot, self.release_steps, then="retreat")
        if eef[2] > self.release_z + self.retreat_height:
            return self.finish(eef, rot)
        return self.retreat(eef, rot)
