"""Door: grasp the lever handle, turn it up until the latch clears the frame, pull the door open.

The latch tip sits behind the frame post while the lever is horizontal; turning the lever ~1.3 rad
swings it clear. The door opens towards the robot, so the pull follows the arc around the hinge;
robosuite counts it open past 0.3 rad.
"""

from __future__ import annotations

import numpy as np
from robosuite.utils import transform_utils as T

from vla.data.experts.base import CLOSE, OPEN, register_expert
from vla.data.experts.geometry import eef_rotation, rotate_towards, within
from vla.data.experts.phases import PhasedExpert


def joint_frame(env, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """World anchor point and unit axis of a hinge joint."""
    jid = env.sim.model.joint_name2id(joint)
    return env.sim.data.xanchor[jid].copy(), env.sim.data.xaxis[jid].copy()


def rotate(vec: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """`vec` (a vector or a rotation matrix) turned by `angle` about the unit `axis`."""
    return T.quat2mat(T.axisangle2quat(axis * angle)) @ vec


def facing(approach: np.ndarray) -> np.ndarray:
    """Fingers pointing along `approach` (horizontal), closing vertically, the hand's top side down.

    Of the two vertical grips, this one leaves the last wrist joint ~2 rad of room to roll the lever up.
    """
    z = approach / np.linalg.norm(approach)
    x = np.array([0.0, 0.0, -1.0])
    return np.column_stack([x, np.cross(z, x), z])


@register_expert("Door")
class DoorExpert(PhasedExpert):
    """clear -> front -> reach -> close -> turn (the lever up, on its arc) -> pull (the door, on its arc).

    The fingers come at the lever horizontally and pinch it top and bottom: from above, the Panda
    hand (20 cm wide along its closing axis) would hit the door panel 8 cm behind the lever. Turning
    the lever up rolls the wrist away from its joint limit (down would roll it into the limit).
    Random per episode: where along the lever the fingers close, stand-off distance and offset,
    approach angle, how far the lever is turned, turn and pull speeds, a drift of the pull, pauses.
    """

    def plan(self, env, obs: dict) -> None:
        self.begin("clear")
        self.latch_joint, self.hinge_joint = env.door.joints[1], env.door.joints[0]
        _, axis = joint_frame(env, self.latch_joint)  # points from the handle into the door
        self.grasp_frac = float(self.rng.uniform(0.7, 1.05))  # of the site's radius; the tip is at 1.2
        self.grasp_depth = float(self.rng.uniform(-0.005, 0.008))
        swing = float(self.rng.uniform(-0.25, 0.25))  # approach angle about the vertical
        self.approach = rotate(axis, np.array([0.0, 0.0, 1.0]), swing)
        self.standoff = float(self.rng.uniform(0.06, 0.12))
        self.offset = self.jitter()
        self.close_steps = 8 + self.pause()
        self.turn_to = float(self.rng.uniform(1.3, 1.45))  # rad; the latch clears the post at ~1.2
        self.turn_rate = float(self.rng.uniform(0.12, 0.25))  # rad of lever lead per step
        self.pull_lead = float(self.rng.uniform(0.1, 0.2))  # rad of hinge lead per step
        self.pull_drift = float(self.rng.uniform(-0.2, 0.2))  # up or down, per metre pulled

    def grasp_point(self, env, obs: dict) -> np.ndarray:
        """This episode's grip on the lever as it is now (a bump may have turned it a little)."""
        anchor, axis = joint_frame(env, self.latch_joint)
        handle = obs["handle_pos"]
        radial = handle - anchor - axis * (axis @ (handle - anchor))  # latch axis -> handle site
        return anchor + axis * (axis @ (handle - anchor) + self.grasp_depth) + radial * self.grasp_frac

    def facing_error(self, env) -> float:
        """How far the wrist is turned from facing the lever, in OSC rotation units (0.5 rad), capped at 10."""
        return float(np.linalg.norm(rotate_towards(env, facing(self.approach), 10.0)))

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        qpos = float(np.ravel(obs["handle_qpos"])[0])
        if self.phase in ("clear", "front", "reach", "close"):
            grasp = self.grasp_point(env, obs)
            rot = rotate_towards(env, facing(self.approach), self.speed)
            if self.phase == "clear":  # turn the wrist well away from the lever: the fingers sweep 10 cm
                target = grasp - self.approach * (self.standoff + 0.1) + self.offset
                ready = within(eef, target, 0.04) and self.facing_error(env) < 0.3
                return self.go(eef, target, OPEN, rot, until=ready, then="front")
            if self.phase == "front":
                target = grasp - self.approach * self.standoff + self.offset * 0.5
                ready = within(eef, target, 0.015) and self.facing_error(env) < 0.1
                return self.go(eef, target, OPEN, rot, until=ready, then="reach")
            if self.phase == "reach":  # a finger caught on the lever times out: back off and come again
                arrived = within(eef, grasp, 0.008)
                return self.reach_or_retry(
                    env, obs, eef, grasp, rot, arrived=arrived, then="close", timeout=40
                )
            action = self.hold(eef, CLOSE, rot, self.close_steps, then="turn")
            if self.phase == "turn":  # just closed: the grip turns with the lever from here on
                anchor, _ = joint_frame(env, self.latch_joint)
                self.held_rot = eef_rotation(env)
                self.held_arm = eef - anchor
                self.held_qpos = qpos
            return action
        if self.phase == "turn":
            anchor, axis = joint_frame(env, self.latch_joint)
            angle = max(qpos - self.turn_rate, -self.turn_to - 0.1) - self.held_qpos
            target = anchor + rotate(self.held_arm, axis, angle)
            grip = rotate(self.held_rot, axis, angle)
            if qpos < -self.turn_to:
                self.phase, self.held_rot = "pull", rotate(self.held_rot, axis, qpos - self.held_qpos)
                self.held_hinge = float(np.ravel(obs["hinge_qpos"])[0])
            return self.move_towards(eef, target, CLOSE, rotate_towards(env, grip, self.speed))
        # pull: lead the grasp point and the grip around the hinge, the lever still held turned
        hinge, up = joint_frame(env, self.hinge_joint)
        opened = float(np.ravel(obs["hinge_qpos"])[0]) - self.held_hinge
        target = hinge + rotate(eef - hinge, up, self.pull_lead)
        target[2] += self.pull_drift * np.linalg.norm(target - eef)
        grip = rotate(self.held_rot, up, opened + self.pull_lead)
        return self.move_towards(eef, target, CLOSE, rotate_towards(env, grip, self.speed))
