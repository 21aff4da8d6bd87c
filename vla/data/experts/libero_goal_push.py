"""Sliding a flat object wider than the fingers open (the plate) over its surface, pressed under the
closed fingertips along a planned way (`Push`)."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE
from vla.data.experts.geometry import rotate_towards, top_down, within
from vla.data.experts.libero import wrist_safe_yaw
from vla.data.experts.libero_goal_hand import upright_yaw
from vla.data.experts.libero_goal_paths import plan_path
from vla.data.experts.libero_goal_places import Place
from vla.data.experts.libero_goal_scene import instance_box, position, scene_boxes
from vla.data.experts.libero_goal_skill import Skill


class Push(Skill):
    """transit -> hover (over the object's middle) -> press (closed fingertips down on its floor) -> slide
    (through the waypoints, the object dragged along by the fingertips' friction) -> leave (up).

    For flat objects wider than the fingers open (a plate), moved over the surface they stand on; `place`
    says where their reference point goes. The Panda's finger pads grip twice as hard as the table does
    (friction 2 against 0.95), so a pressed plate follows the hand; its rim is too low and shallow to push
    against (1.5 cm over 3.6 cm) and the cabinet's handles leave no room behind it for the hand."""

    goal_tolerance = 0.012  # m: the reference point this near the goal ends the slide
    waypoint_tolerance = 0.02
    slip_tolerance = 0.03  # m the object may move under the fingertips before they press again
    slide_timeout = 150

    def __init__(self, rng, noise, target: str, place: Place) -> None:
        super().__init__(rng, noise)
        self.target, self.place = target, place

    def draw(self, env, obs: dict) -> None:
        low, high = instance_box(env, self.target)
        self.radius = 0.5 * float(min(high[:2] - low[:2]))
        self.place.draw(env, self.rng, self.radius, self.target)
        self.goal = self.place.point(env)
        self.waypoints = self.route(env)
        self.begin("transit")
        self.press_offset = self.rng.normal(0.0, 0.006, 2).clip(-0.012, 0.012)
        self.hover_height = float(self.rng.uniform(0.03, 0.07))
        self.leave_height = float(self.rng.uniform(0.04, 0.08))
        first = self.waypoints[0] - position(env, self.target)[:2]
        along = float(np.arctan2(first[1], first[0])) + float(self.rng.uniform(-0.2, 0.2))
        self.yaw = wrist_safe_yaw(env, upright_yaw(env), along)  # the hand's length along the way
        self.pressed = None

    def route(self, env) -> list[np.ndarray]:
        """Waypoints from where the object is to the goal that sweep its footprint past everything standing
        higher than its own floor (`plan_path`); just the goal where the straight way is clear."""
        start = position(env, self.target)
        low, _ = instance_box(env, self.target)
        boxes = scene_boxes(env, exclude=(self.target,))
        return plan_path(boxes, start[:2], self.goal, self.radius + 0.01, float(low[2]) + 0.005)

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        centre = position(env, self.target)
        _, high = instance_box(env, self.target)
        press_z = float(centre[2])  # commanded under the floor's top: the arm's stiffness presses down
        point = centre[:2] + self.press_offset
        if self.phase == "transit":
            above = np.append(point, high[2] + self.hover_height)
            return self.transit(env, eef, above, CLOSE, rot, then="hover", exclude=(self.target,))
        if self.phase == "hover":
            above = np.append(point, high[2] + self.hover_height)
            return self.go(eef, above, CLOSE, rot, until=within(eef, above, 0.015), then="press")
        if self.phase == "press":
            pressed = self.steps_in_phase > 4 and eef[2] < centre[2] + 0.016
            if pressed:
                self.pressed = eef[:2] - centre[:2]
            return self.go(eef, np.append(point, press_z), CLOSE, rot, until=pressed, then="slide")
        if self.phase == "slide":
            if np.linalg.norm(eef[:2] - centre[:2] - self.pressed) > self.slip_tolerance:
                return self.start_over(env, obs, eef, rot)  # it slid out from under the fingertips
            aim = self.waypoints[0]
            left = float(np.linalg.norm(aim - centre[:2]))
            if len(self.waypoints) > 1 and left < self.waypoint_tolerance:
                self.waypoints.pop(0)
            done = len(self.waypoints) == 1 and left < self.goal_tolerance
            way = np.clip(aim - centre[:2], -0.03, 0.03)
            target = np.append(eef[:2] + way, press_z)
            return self.go(
                eef, target, CLOSE, rot, until=done or self.steps_in_phase > self.slide_timeout, then="leave"
            )
        if eef[2] > high[2] + self.leave_height:
            return self.finish(eef, rot)
        return self.move_towards(eef, np.append(eef[:2], high[2] + self.leave_height + 0.01), CLOSE, rot)
