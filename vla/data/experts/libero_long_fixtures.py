"""The LIBERO-10 skills for the stove's knob (gripped across its ridge and twisted past on) and the
drawer (pushed shut by its handle, the hand pitched back to clear the cabinet's face)."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import gripper_yaw, nearest_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.libero import owner, world_box
from vla.data.experts.libero_long_geometry import angle_of, pointing
from vla.data.experts.libero_long_scene import drawer_joint
from vla.data.experts.libero_long_skill import Skill
from vla.data.experts.libero_long_wrist import nearer_pitched, rotation_error, turning_yaw
from vla.data.experts.phases import GRASP_PHASES


class TurnKnob(Skill):
    """hover -> descend -> close (across the knob's ridge) -> twist -> release -> retreat, then done.

    The knob turns about a vertical axis; LIBERO counts the stove on from 0.5 rad. The twist rides the
    grip point round the axis (the ridge sits off it) while the wrist turns, and stops once the knob is
    well past the on position."""

    grasp_tolerance = 0.008
    descend_timeout = 40
    ridge_geom = "g19"  # the knob's raised grip

    def __init__(self, rng, noise, stove: str) -> None:
        super().__init__(rng, noise)
        self.stove = stove

    def knob_angle(self, env) -> float:
        return float(env.sim.data.get_joint_qpos(f"{self.stove}_button"))

    def plan(self, env, obs: dict) -> None:
        sim = env.sim
        joint = sim.model.joint_name2id(f"{self.stove}_button")
        self.axis_point = np.array(sim.data.xanchor[joint])
        self.turn_sign = float(np.sign(sim.data.xaxis[joint][2]) or 1.0)
        g = sim.model.geom_name2id(f"{self.stove}_{self.ridge_geom}")
        rot, half = sim.data.geom_xmat[g].reshape(3, 3), sim.model.geom_size[g]
        flat = [i for i in range(3) if abs(rot[2, i]) < 0.7]
        narrow = min(flat, key=lambda i: half[i])
        top = float(sim.data.geom_xpos[g][2] + np.abs(rot[2]) @ half)
        self.grasp = np.append(sim.data.geom_xpos[g][:2], top - 0.015)
        self.start_angle = self.knob_angle(env)
        self.turn = float(self.rng.uniform(0.65, 0.9))
        self.begin("hover")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.hover_height = float(self.rng.uniform(0.04, 0.08))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 6 + min(self.pause(), 3)
        self.retreat_steps = 6 + min(self.pause(), 4)
        self.yaw = self.twist_safe_yaw(env, angle_of(rot[:2, narrow]))

    def twist_safe_yaw(self, env, target: float) -> float:
        """The twin of `target` (modulo pi) that leaves the wrist farthest from its stops over the twist:
        a top-down grip turns the last joint by about minus the yaw change."""
        current = gripper_yaw(env)
        wrist = float(env.robots[0]._joint_positions[-1])
        nearest = nearest_yaw(current, target, np.pi)
        twins = [nearest + k * np.pi for k in (-1, 0, 1) if abs(nearest + k * np.pi - current) < np.pi - 0.05]
        middle = 0.5 * self.turn_sign * self.turn
        return min(twins, key=lambda y: abs(wrist - (y - current) - middle))

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.08

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        turned = self.turn_sign * (self.knob_angle(env) - self.start_angle)
        if self.phase in GRASP_PHASES:
            rot = rotate_towards(env, top_down(self.yaw), self.speed)
            return self.grasp_step(env, obs, eef, self.grasp, self.grasp, rot)
        if self.phase == "lift":  # the grasp's next phase: here the twist
            lead = min(turned + 0.3, self.turn)
            yaw = self.yaw + self.turn_sign * lead
            rot = rotate_towards(env, top_down(yaw), 0.3)
            c, s = np.cos(self.turn_sign * turned), np.sin(self.turn_sign * turned)
            arm = self.grasp[:2] - self.axis_point[:2]
            target = np.append(
                self.axis_point[:2] + np.array([c * arm[0] - s * arm[1], s * arm[0] + c * arm[1]]),
                self.grasp[2],
            )
            done = turned >= self.turn - 0.05 or self.steps_in_phase > 60
            return self.go(eef, target, CLOSE, rot, until=done, then="release")
        rot = rotate_towards(env, top_down(gripper_yaw(env)), self.speed)
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="retreat")
        return self.finish_after_retreat(eef, rot, self.retreat_steps)


class PushDrawer(Skill):
    """approach (behind the handle, above it, the hand pitched back) -> lower -> push (along the slide
    until the drawer is shut) -> back (away and up), then done.

    The fingers push the handle's bar, closed and leading: a hand pointing straight down would reach the
    cabinet's face before the drawer is in, so it is tilted back by `pitch`."""

    pitch_range = (0.45, 0.65)  # rad off vertical, the fingertips ahead of the hand

    def __init__(self, rng, noise, region: str) -> None:
        super().__init__(rng, noise)
        self.region = region

    def plan(self, env, obs: dict) -> None:
        sim = env.sim
        joint = drawer_joint(env, self.region)
        if joint is None:
            raise ValueError(f"{self.region!r} moves with no slide joint: not a drawer's region")
        self.joint = joint
        body = sim.model.jnt_bodyid[self.joint]
        self.geoms = [
            g
            for g in range(sim.model.ngeom)
            if sim.model.geom_bodyid[g] == body and sim.model.geom_contype[g]
        ]
        self.closed = float(
            env.get_object(owner(self.region, env.fixtures_dict)).object_properties["articulation"][
                "default_close_ranges"
            ][0]
        )
        self.begin("approach")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.yaw, self.pitch = nearer_pitched(
            env, angle_of(self.push_direction(env)) - np.pi / 2, float(self.rng.uniform(*self.pitch_range))
        )
        self.standoff = float(self.rng.uniform(0.04, 0.06))
        self.above = float(self.rng.uniform(0.05, 0.09))
        self.aim = self.rng.normal(0.0, 0.003, 2)  # lateral and vertical miss of the bar's centre
        self.back_steps = 8 + min(self.pause(), 4)
        self.overshoot = float(self.rng.uniform(0.002, 0.006))

    def push_direction(self, env) -> np.ndarray:
        """The way the drawer goes in (the slide's axis, towards increasing joint position), horizontal."""
        axis = np.array(env.sim.data.xaxis[self.joint])
        return np.append(axis[:2], 0.0) / np.linalg.norm(axis[:2])

    def bar(self, env, push: np.ndarray) -> np.ndarray:
        """The middle of the front face of the handle's bar: of the drawer's geoms the one reaching farthest
        out against the push."""
        boxes = [world_box(env.sim, [g]) for g in self.geoms]
        fronts = [float(np.minimum(lo * push, hi * push).sum()) for lo, hi in boxes]
        g = int(np.argmin(fronts))
        middle = (boxes[g][0] + boxes[g][1]) / 2
        side = np.array([-push[1], push[0], 0.0])
        aim = self.aim[0] * side + np.array([0.0, 0.0, self.aim[1]])
        return middle + (fronts[g] - middle @ push) * push + aim

    def opening(self, env) -> float:
        """How far the drawer still is from shut (m)."""
        return self.closed + self.overshoot - float(env.sim.data.qpos[env.sim.model.jnt_qposadr[self.joint]])

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        push = self.push_direction(env)
        yaw = self.yaw  # closing across the push: the hand is thin along it
        pitched = pointing(yaw, self.pitch)
        contact = self.bar(env, push)
        behind = contact - self.standoff * push
        above = behind + np.array([0.0, 0.0, self.above])
        if self.phase == "approach":  # out in front of the drawer first, the hand as it was
            rot = rotate_towards(env, top_down(gripper_yaw(env)), self.speed)
            return self.go(eef, above, CLOSE, rot, until=within(eef, above, 0.03), then="turn")
        if self.phase == "turn":  # the wrist turned the safe way round, then pitched
            if yaw_error(env, yaw, 2 * np.pi) > 0.3:
                rot = rotate_towards(env, top_down(turning_yaw(env, yaw)), self.speed)
            else:
                rot = rotate_towards(env, pitched, self.speed)
            ready = rotation_error(env, pitched) < 0.12
            return self.go(eef, above, CLOSE, rot, until=ready, then="lower")
        rot = rotate_towards(env, pitched, self.speed)
        if self.phase == "lower":
            return self.go(eef, behind, CLOSE, rot, until=within(eef, behind, 0.012), then="push")
        if self.phase == "push":
            remaining = self.opening(env)
            target = contact + (min(remaining, 0.03) + 0.004) * push
            done = remaining < 0.0 or self.steps_in_phase > 90
            return self.go(eef, target, CLOSE, rot, until=done, then="back")
        if self.steps_in_phase >= self.back_steps:
            self.finished = True
        return self.move_towards(eef, above, CLOSE, rot)
