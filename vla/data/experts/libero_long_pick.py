"""Pick-and-place for LIBERO-10: bowls and mugs by the rim, moka pots by the handle, anything else
from above across its narrow side, the grasp that meets the fewest neighbours; carried above what is on
the way and lowered until it rests or the hand is about to touch the place's walls."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import gripper_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.libero import body_geoms, narrow_yaw, world_box, wrist_safe_yaw
from vla.data.experts.libero_long_geometry import HAND_LIFT, angle_of, hand_hits, swept_top, wrap
from vla.data.experts.libero_long_scene import (
    category,
    drawer_front_shift,
    gripper_geoms,
    obstacle_boxes,
    place_owner,
    place_position,
    region_narrow_yaw,
    root_body,
    scene_solids,
    span_across,
    surface_below,
)
from vla.data.experts.libero_long_skill import Move, Skill
from vla.data.experts.phases import GRASP_PHASES

RIM_GRASPED = ("akita_black_bowl", "porcelain_mug", "white_yellow_mug", "red_coffee_mug")
HANDLE_GEOM = {"moka_pot": "g14"}  # the handle's vertical bar: gripped across its thickness
# how far below its top an object is gripped across (m; 3 cm else): the book near its top edge, so that it
# goes down into the caddy's compartment before the hand meets the compartment's walls
GRASP_DEPTH = {"black_book": 0.024}


class PickPlace(Skill):
    """hover -> descend -> close -> lift -> over -> lower -> release -> retreat, then done."""

    hover_tolerance = 0.02
    descend_timeout = 40
    carry_margin = 0.05  # m the object's bottom clears what lies on its way
    rim_inset = 0.012  # bowl: how far inside the rim's outer edge the fingers close

    def __init__(self, rng, noise, move: Move) -> None:
        super().__init__(rng, noise)
        self.move = move

    # planning -------------------------------------------------------------------------
    def plan(self, env, obs: dict) -> None:
        sim, move = env.sim, self.move
        self.target = move.target
        self.kind = category(move.target)
        self.body = sim.model.body_name2id(root_body(env, move.target))
        self.target_geoms = body_geoms(sim, root_body(env, move.target))
        self.place_owner = None if move.spot is not None else place_owner(env, move.place)
        self.place_geoms = body_geoms(sim, root_body(env, self.place_owner)) if self.place_owner else []
        low, high = world_box(sim, self.target_geoms)
        self.start_top = float(high[2])
        self.height = float(high[2] - low[2])
        self.begin("hover")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.hover_height = float(self.rng.uniform(0.04, 0.08))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 6 + min(self.pause(), 3)
        self.clearance = float(self.rng.uniform(0.0, 0.05))
        self.drop_jitter = self.rng.normal(0.0, 0.004, 2)
        self.retreat_steps = 6 + min(self.pause(), 4)
        centre = sim.data.body_xpos[self.body]
        current = gripper_yaw(env)
        self.boxes = obstacle_boxes(env, {self.target})
        self.solids = scene_solids(env, {self.target})
        self.slot = np.asarray(self.move.slot) + drawer_front_shift(env, self.move.place)
        drop = self.place_xy(env) + self.slot
        self.drop_lift = surface_below(env, np.append(drop, 1.6), self.body) - float(low[2])
        self.drop_shift = np.append(drop - centre[:2], self.drop_lift)  # the body's move to the drop point
        if self.kind in RIM_GRASPED:
            offset, yaw = self.rim_grasp(env, centre, low, high)
        elif self.kind in HANDLE_GEOM:
            offset, yaw = self.handle_grasp(env, centre)
        else:
            offset, yaw = self.side_grasp(env, centre, low, high)
        self.grasp_offset = offset
        self.yaw = wrist_safe_yaw(env, current, yaw)
        self.fit_yaw = self.fitting_yaw(env, yaw)
        self.place_yaw: float | None = None

    def robot_bearing(self, env, point: np.ndarray) -> float:
        """The horizontal direction from `point` towards the robot's base."""
        base = np.asarray(env.robots[0].base_pos[:2])
        return angle_of(base - point[:2])

    def rim_grasp(self, env, centre, low, high) -> tuple[np.ndarray, float]:
        """A wall segment of the rim facing the robot (a random angle about that, away from a mug's
        handle): the fingers close across the wall, one inside the cup, one outside."""
        sim = env.sim
        tops = [(g, *world_box(sim, [g])) for g in self.target_geoms]
        top = max(h[2] for _, _, h in tops)
        rim = [(lo + hi) / 2 for _, lo, hi in tops if hi[2] > top - 0.005]
        cup = np.mean(rim, axis=0)[:2] if len(rim) >= 6 else (low[:2] + high[:2]) / 2
        radius = 0.5 * float(min(high[0] - low[0], high[1] - low[1]))
        if len(rim) >= 6:
            radius = float(np.max([np.linalg.norm(p[:2] - cup) for p in rim])) + 0.003
        handle = [
            (lo + hi) / 2 for _, lo, hi in tops if np.linalg.norm((lo + hi)[:2] / 2 - cup) > radius + 0.005
        ]
        wanted = self.robot_bearing(env, cup) + float(self.rng.uniform(-0.6, 0.6))
        away = angle_of(np.mean(handle, axis=0)[:2] - cup) if handle else None

        def grasp_at(angle: float) -> np.ndarray:
            offset = (radius - self.rim_inset) * np.array([np.cos(angle), np.sin(angle)])
            return np.append(cup + offset, top - 0.02)

        angles = [
            a
            for a in wanted + np.linspace(-np.pi, np.pi, 48, endpoint=False)
            if away is None or abs(wrap(a - away)) > 1.15
        ]
        best = min(angles, key=lambda a: (*self.grasp_cost(grasp_at(a), a), abs(wrap(a - wanted))))
        return grasp_at(best) - centre, best

    def fitting_yaw(self, env, grasp_yaw: float) -> float | None:
        """The grip yaw (modulo pi) that turns the object's narrow side across a slot it would not fit in
        otherwise (the book into the caddy's compartment); None where it goes in as it is."""
        region = region_narrow_yaw(env, self.move.place)
        narrow = narrow_yaw(env.sim, self.target_geoms)
        if region is None or narrow is None or self.kind in RIM_GRASPED + tuple(HANDLE_GEOM):
            return None
        long = span_across(env.sim, self.target_geoms, narrow + np.pi / 2)
        if long < 2 * region[1]:
            return None
        return region[0] + (grasp_yaw - narrow)

    def grasp_cost(self, grip: np.ndarray, yaw: float) -> tuple[int, int]:
        """How much of the hand meets the neighbours where it grips the object, then where it sets it down."""
        hand = top_down(yaw)
        return hand_hits(self.solids, grip, hand), hand_hits(self.solids, grip + self.drop_shift, hand)

    def handle_grasp(self, env, centre) -> tuple[np.ndarray, float]:
        """The handle's bar, fingers closing across it (perpendicular to the handle's plane)."""
        sim = env.sim
        name = f"{self.target}_{HANDLE_GEOM[self.kind]}"
        g = sim.model.geom_name2id(name)
        lo, hi = world_box(sim, [g])
        point = (lo + hi) / 2
        out = point[:2] - centre[:2]  # from the body's axis out along the handle
        yaw = angle_of(out) + np.pi / 2
        return np.array([*(point[:2] - centre[:2]), hi[2] - 0.012 - centre[2]]), yaw

    def side_grasp(self, env, centre, low, high) -> tuple[np.ndarray, float]:
        """From above across the narrow side, near the top; of the yaws and the points along the long side
        that the fingers span, the one whose hand comes down clear of the neighbours (nearest a random
        yaw about the narrow side where several are)."""
        sim = env.sim
        height = float(high[2] - low[2])
        middle = (low + high) / 2
        narrow = narrow_yaw(sim, self.target_geoms)
        spread = float(self.rng.uniform(-0.25, 0.25))
        base = gripper_yaw(env) if narrow is None else narrow
        grip_z = high[2] - min(GRASP_DEPTH.get(self.kind, 0.03), 0.4 * height)
        slack = (
            0.0
            if narrow is None
            else max(0.0, 0.5 * span_across(sim, self.target_geoms, base + np.pi / 2) - 0.015)
        )
        candidates = []
        for d in spread + np.linspace(-1.2, 1.2, 25):
            if narrow is not None and span_across(sim, self.target_geoms, base + d) > 0.07:
                continue
            along = np.array([-np.sin(base), np.cos(base)])  # the long side
            for shift in np.linspace(-slack, slack, 5):
                grip = np.append(middle[:2] + shift * along, grip_z)
                cost = (*self.grasp_cost(grip, base + d), abs(d - spread) + 5 * abs(shift))
                candidates.append((cost, grip, base + d))
        if not candidates:
            return np.append(middle[:2], grip_z) - centre, base + spread
        _, grip, yaw = min(candidates, key=lambda c: c[0])
        return grip - centre, float(yaw)

    # stepping -------------------------------------------------------------------------
    def place_xy(self, env) -> np.ndarray:
        if self.move.spot is not None:
            return np.asarray(self.move.spot, dtype=float)
        return place_position(env, self.move.place)[:2]

    def goal_xy(self, env) -> np.ndarray:
        return self.place_xy(env) + self.slot + self.drop_jitter

    def carry_height(self, env, start_xy: np.ndarray, goal_xy: np.ndarray) -> float:
        """The top of everything within the object's reach of the straight way to the goal, as it stands
        now that the object is in hand."""
        boxes = obstacle_boxes(env, {self.target})
        return swept_top(boxes, start_xy, goal_xy, 0.5 * self.height + 0.04)

    def rest_height(self, env, eef: np.ndarray, obj_low: float, goal_xy: np.ndarray) -> float:
        """The surface the object will rest on: straight below its bottom at the drop point (`goal_xy`, where
        its body goes)."""
        return surface_below(env, np.array([*goal_xy, obj_low - 0.002]), self.body)

    def hand_blocked(self, env) -> bool:
        """Whether the gripper is about to touch the place's own geoms (basket rim, caddy walls)."""
        if not self.place_geoms:
            return False
        lo, hi = world_box(env.sim, gripper_geoms(env))
        for g in self.place_geoms:
            glo, ghi = world_box(env.sim, [g])
            if np.all(hi[:2] > glo[:2]) and np.all(lo[:2] < ghi[:2]) and lo[2] < ghi[2] + 0.012:
                return True
        return False

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.1

    def grasp_reached(self, obs: dict, eef: np.ndarray, grasp: np.ndarray) -> bool:
        """A fingertip resting on the rim or the item stops the descent short: close if the fingers are
        around the grasp point all the same."""
        low_enough = self.steps_in_phase > 12 and eef[2] < grasp[2] + 0.02
        return within(eef, grasp, 0.01) or (low_enough and np.linalg.norm((grasp - eef)[:2]) < 0.012)

    def grasped(self) -> None:
        self.carry_z = None
        self.held_at = None  # the grip point in the object's frame, read on the first carrying step

    def slipped(self, env, eef: np.ndarray) -> bool:
        """Whether the object moved in the fingers (in its own frame: turning it in hand is no slip)."""
        rot = env.sim.data.body_xmat[self.body].reshape(3, 3)
        local = rot.T @ (eef - env.sim.data.body_xpos[self.body])
        if self.held_at is None:  # the first carrying step: the turn for the slot starts from the wrist now
            self.held_at = local
            if self.fit_yaw is not None:
                self.place_yaw = wrist_safe_yaw(env, gripper_yaw(env), self.fit_yaw)
        return bool(np.linalg.norm(local - self.held_at) > 0.04)

    def stalled(self, eef: np.ndarray, steps: int = 8) -> bool:
        """Whether the lowering has stopped going down (something under the object or the hand holds it up):
        no step of the last `steps` came 2 mm lower than the phase had been before them."""
        if self.steps_in_phase == 1:
            self.heights = []
        self.heights.append(float(eef[2]))
        if len(self.heights) <= steps:
            return False
        return min(self.heights[-steps:]) > min(self.heights[:-steps]) - 0.002

    def cruise(self, eef: np.ndarray, grasp: np.ndarray, rot) -> np.ndarray:
        """Towards the hover point, the hand above whatever stands on the way (it comes down vertically)."""
        top = swept_top(self.boxes, eef, grasp, 0.06)
        hover = grasp + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
        z = max(hover[2], top + HAND_LIFT + 0.03)
        return self.move_towards(eef, np.append(hover[:2], z), OPEN, rot)

    def step(self, env, obs: dict) -> np.ndarray:
        sim = env.sim
        eef = obs["robot0_eef_pos"]
        obj = np.array(sim.data.body_xpos[self.body])
        carrying = self.place_yaw is not None and self.phase not in GRASP_PHASES
        yaw = self.place_yaw if carrying else self.yaw
        rot = rotate_towards(env, top_down(yaw), 0.4 * self.speed if carrying else self.speed)
        if self.phase in GRASP_PHASES:
            grasp = obj + self.grasp_offset
            if self.phase == "hover" and np.linalg.norm((grasp - eef)[:2]) > 0.03:
                return self.cruise(eef, grasp, rot)
            return self.grasp_step(env, obs, eef, grasp, grasp, rot)
        hold = eef - obj
        low, _ = world_box(sim, self.target_geoms)
        goal = self.goal_xy(env)
        if self.carry_z is None:
            clear = self.carry_height(env, obj[:2], goal)
            self.carry_z = max(clear, self.start_top) + self.carry_margin + self.clearance + (eef[2] - low[2])
        if self.phase in ("lift", "over", "lower") and self.slipped(env, eef):
            return self.start_over(env, obs, eef, rot)
        if self.phase == "lift":
            return self.rise(eef, max(self.carry_z, eef[2]), rot, margin=0.03, then="over")
        over = np.append(goal + hold[:2], self.carry_z)
        if self.phase == "over":
            turned = (
                self.place_yaw is None or yaw_error(env, self.place_yaw) < 0.1 or self.steps_in_phase > 60
            )
            there = within(eef[:2], over[:2], 0.012) or (self.steps_in_phase > 40 and within(eef, over, 0.03))
            return self.go(eef, over, CLOSE, rot, until=there and turned, then="lower")
        if self.phase == "lower":
            if self.steps_in_phase == 1:  # cast from high up: a ray starting inside the surface misses it
                self.rest = self.rest_height(env, eef, float(low[2]), goal)
            rest = self.rest
            target = np.append(over[:2], eef[2] - (low[2] - rest))
            arrived = (
                low[2] < rest + 0.008
                or self.hand_blocked(env)
                or self.stalled(eef)
                or self.steps_in_phase > 60
            )
            return self.go(eef, target, CLOSE, rot, until=arrived, then="release")
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="retreat")
        return self.finish_after_retreat(eef, rot, self.retreat_steps)
