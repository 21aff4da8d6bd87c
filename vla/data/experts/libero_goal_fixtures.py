"""The LIBERO-Goal skills that move a fixture's joint: a drawer pulled or pushed by its handle
(`MoveDrawer`), the stove's knob twisted by its grip (`TurnKnob`)."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import gripper_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.libero import wrist_safe_yaw
from vla.data.experts.libero_goal_hand import hand_hits, pointing, rotation_error, upright_yaw
from vla.data.experts.libero_goal_scene import geom_boxes, instance, joint_qpos, scene_boxes
from vla.data.experts.libero_goal_skill import PRE_CLOSE, Skill


class MoveDrawer(Skill):
    """turn (to a point before the handle, the grip tilted towards it) -> reach (fingers round the
    handle) -> close -> slide (until the drawer is `open_to` out) -> release -> back (away from the
    handle) -> upright (up, fingers pointing down again; skipped with `upright=False`, where the next skill
    turns the wrist on its own way over, as a pick's transit does).

    The fingers close across the handle in the vertical plane of the pull, pointing at the drawer and
    down by the steepest of `tilts` whose hand clears the cabinet (the handle above the middle drawer's
    wants the hand level; the top drawer's takes 45 degrees, half the turn), since a top-down hand (12 cm
    tall, 21 cm long) meets the cabinet's top or the handle above.

    `region` is one of the drawer's regions (`wooden_cabinet_1_middle_region`); its site names the
    drawer's slide joint. The slide pulls out towards negative joint positions (LIBERO's `Open`: below
    -0.14 m for the wooden cabinet; `Close`: above 0)."""

    standoff = (0.05, 0.08)  # m before the handle, along the fingers, where the hand has turned
    tilts = (45.0, 30.0, 15.0, 0.0)  # degrees below level the fingers may point, steepest first
    slide_timeout = 70

    def __init__(self, rng, noise, region: str, open_to: float, upright: bool = True) -> None:
        super().__init__(rng, noise)
        self.region, self.open_to, self.upright = region, open_to, upright

    def draw(self, env, obs: dict) -> None:
        joints = env.object_sites_dict[self.region].joints
        if not joints:
            raise ValueError(f"region {self.region!r} moves with no joint: it is not a drawer's")
        self.joint = joints[0]
        model = env.sim.model
        self.joint_id = model.joint_name2id(self.joint)
        self.drawer_geoms = [
            g for g in range(model.ngeom) if model.geom_bodyid[g] == model.jnt_bodyid[self.joint_id]
        ]
        self.begin("turn")
        self.front = float(self.rng.uniform(*self.standoff))
        self.rise_above = float(self.rng.uniform(0.01, 0.04))
        self.grip_offset = self.rng.normal(0.0, 0.004, 3) * np.array([1.0, 0.0, 0.5])
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 3 + min(self.pause(), 2)
        self.target_out = self.open_to + float(self.rng.uniform(0.0, 0.006))
        self.back_off = float(self.rng.uniform(0.04, 0.06))
        self.grip_rot = self.clear_tilt(env)

    def tilted(self, pull: np.ndarray, degrees: float, closing_up: float) -> np.ndarray:
        """The grip pointing at the drawer (against `pull`) and `degrees` down, closing in that plane."""
        a = np.radians(degrees)
        down = np.array([0.0, 0.0, -1.0])
        direction = -pull * np.cos(a) + down * np.sin(a)
        return pointing(direction, closing_up * (-down * np.cos(a) - pull * np.sin(a)))

    def clear_tilt(self, env) -> np.ndarray:
        """The steepest tilt whose hand clears the scene at the handle and before it (of the two closing
        senses, the nearer turn); level where none does."""
        pull = self.pull_direction(env)
        grip = self.handle(env, pull) - 0.003 * pull
        boxes = scene_boxes(env)
        rot = None
        for degrees in self.tilts:
            rot = min(
                (self.tilted(pull, degrees, s) for s in (1.0, -1.0)), key=lambda r: rotation_error(env, r)
            )
            poses = [grip - t * rot[:, 2] for t in (0.0, 0.03, self.front)]
            if not any(hand_hits(boxes, pose, rot, fingers=True) for pose in poses):
                return rot
        return rot

    def pull_direction(self, env) -> np.ndarray:
        """Unit vector the drawer comes out along (the slide's axis, against increasing joint position)."""
        return -np.array(env.sim.data.xaxis[self.joint_id])

    def handle(self, env, pull: np.ndarray) -> np.ndarray:
        """Centre of the drawer's handle: its colliding geom farthest out along the pull."""
        centres = env.sim.data.geom_xpos[self.drawer_geoms]
        return np.array(centres[int(np.argmax(centres @ pull))])

    def out(self, env) -> float:
        return -joint_qpos(env, self.joint)

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        pull = self.pull_direction(env)
        level = self.grip_rot
        rot = rotate_towards(env, level, self.speed)
        grip = self.handle(env, pull) + self.grip_offset - 0.003 * pull  # pads round the whole handle
        if self.phase == "turn":
            ahead = grip - self.front * level[:, 2] + np.array([0.0, 0.0, self.rise_above])
            ready = within(eef, ahead, 0.04) and rotation_error(env, level) < 0.25  # reach turns on
            return self.go(eef, ahead, OPEN, rot, until=ready, then="reach")
        if self.phase == "reach":
            action = self.reach_or_retry(
                env, obs, eef, grip, rot, arrived=within(eef, grip, 0.011), then="close", timeout=50
            )
            if within(eef, grip, PRE_CLOSE):
                action[6] = CLOSE
            return action
        if self.phase == "close":
            return self.hold(eef, CLOSE, rot, self.close_steps, then="slide")
        if self.phase == "slide":
            if np.linalg.norm(eef - grip) > 0.04:  # the handle got away from the fingers: grasp it again
                return self.start_over(env, obs, eef, rot)
            remaining = self.target_out - self.out(env)
            done = abs(remaining) < 0.004 or self.steps_in_phase > self.slide_timeout
            target = grip + pull * (remaining + 0.01 * np.sign(remaining))
            return self.go(eef, target, CLOSE, rot, until=done, then="release")
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="back")
        if self.phase == "back":
            backed = grip + self.back_off * pull
            if within(eef, backed, 0.02) and not self.upright:  # clear of the handle: the next skill turns
                return self.finish(eef, rot)
            return self.go(eef, backed, OPEN, rot, until=within(eef, backed, 0.02), then="upright")
        # up, turning the fingers down again (the least turn) before the next skill: its wrist turn is planned
        # from a grip pointing down (`wrist_safe_yaw`)
        upright = top_down(upright_yaw(env))
        above = grip + self.back_off * pull + np.array([0.0, 0.0, self.rise_above + 0.03])
        if rotation_error(env, upright) < 0.3 and eef[2] > above[2] - 0.03:
            return self.finish(eef, rotate_towards(env, upright, self.speed))
        return self.move_towards(eef, above, OPEN, rotate_towards(env, upright, self.speed))


class TurnKnob(Skill):
    """transit -> hover (over the knob's grip) -> descend -> close (across the grip) -> twist (the wrist,
    about the knob's axis, until the joint is at `to`) -> release -> leave (up).

    `fixture` is the stove; its first joint the knob's hinge, and the knob's grip the geom that stands
    highest on the knob's body. `to` is the joint position to reach (LIBERO's `Turnon` for the flat stove:
    at least 0.5 rad); a random overshoot beyond it is drawn per attempt."""

    grip_depth = 0.015  # m: the grip site this far below the grip's top (the fingertips clear the knob)
    twist_timeout = 60

    def __init__(self, rng, noise, fixture: str, to: float) -> None:
        super().__init__(rng, noise)
        self.fixture, self.to = fixture, to

    def draw(self, env, obs: dict) -> None:
        model = env.sim.model
        self.joint = instance(env, self.fixture).joints[0]
        self.joint_id = model.joint_name2id(self.joint)
        knob = model.jnt_bodyid[self.joint_id]
        self.knob_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] == knob])
        self.begin("transit")
        way = np.sign(self.to - self.angle(env)) or 1.0
        self.target_angle = self.to + way * float(self.rng.uniform(0.1, 0.35))
        self.hover_height = float(self.rng.uniform(0.03, 0.07))
        self.hover_offset = self.jitter() * np.array([0.5, 0.5, 0.0])
        self.close_steps = 7 + min(self.pause(), 3)
        self.release_steps = 3 + min(self.pause(), 2)
        self.leave_height = float(self.rng.uniform(0.04, 0.08))
        _, across = self.grip(env)
        self.yaw = wrist_safe_yaw(env, upright_yaw(env), float(np.arctan2(across[1], across[0])))

    def angle(self, env) -> float:
        return joint_qpos(env, self.joint)

    def grip(self, env) -> tuple[np.ndarray, np.ndarray]:
        """(top centre, unit horizontal axis across it) of the knob's grip: the highest geom on the knob."""
        sim = env.sim
        _, highs = geom_boxes(sim, self.knob_geoms)
        g = self.knob_geoms[int(np.argmax(highs[:, 2]))]
        rot, half = sim.data.geom_xmat[g].reshape(3, 3), sim.model.geom_size[g]
        flat = [i for i in range(3) if abs(rot[2, i]) < 0.7]
        narrow = min(flat, key=lambda i: half[i])
        across = rot[:2, narrow] / np.linalg.norm(rot[:2, narrow])
        return np.append(sim.data.geom_xpos[g][:2], highs[:, 2].max()), across

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        top, _ = self.grip(env)
        grasp = top - np.array([0.0, 0.0, self.grip_depth])
        if self.phase == "twist":
            # the wrist leads the knob round its axis (up, for a joint whose axis points up)
            remaining = self.target_angle - self.angle(env)
            turn = np.sign(env.sim.data.xaxis[self.joint_id][2]) * np.clip(remaining, -0.35, 0.35)
            rot = rotate_towards(env, top_down(gripper_yaw(env) + turn), self.speed)
            done = abs(remaining) < 0.04 or self.steps_in_phase > self.twist_timeout
            return self.go(eef, grasp, CLOSE, rot, until=done, then="release")
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        hover = grasp + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
        if self.phase == "transit":
            return self.transit(env, eef, hover, OPEN, rot, then="hover", exclude=(self.fixture,))
        if self.phase == "hover":
            ready = within(eef, hover, 0.02) and yaw_error(env, self.yaw) < 0.1
            return self.go(eef, hover, OPEN, rot, until=ready, then="descend")
        if self.phase == "descend":
            return self.reach_or_retry(
                env, obs, eef, grasp, rot, arrived=within(eef, grasp, 0.008), then="close", timeout=40
            )
        if self.phase == "close":
            return self.hold(eef, CLOSE, rot, self.close_steps, then="twist")
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="leave")
        if eef[2] > top[2] + self.leave_height:
            return self.finish(eef, rot)
        return self.move_towards(eef, np.append(eef[:2], top[2] + self.leave_height + 0.01), OPEN, rot)
