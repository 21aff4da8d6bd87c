"""The microwave of LIBERO-10: its hinged door (`Door`), swung wide or shut by pushing its top edge
(`SwingDoor`), and a mug carried in by its handle with the hand pitched well over (`IntoMicrowave`), set
down before the mouth first where the pitched hand would meet a neighbour (`microwave_skills`)."""

from __future__ import annotations

import mujoco
import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import gripper_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.libero import body_geoms, world_box, wrist_safe_yaw
from vla.data.experts.libero_long_geometry import FINGER_DROP, angle_of, hand_hits, pointing
from vla.data.experts.libero_long_pick import PickPlace
from vla.data.experts.libero_long_scene import (
    place_position,
    root_body,
    scene_solids,
    solid_geoms,
    surface_below,
)
from vla.data.experts.libero_long_skill import Move, Skill
from vla.data.experts.libero_long_wrist import nearer_pitched, rotation_error, turning_yaw


class Door:
    """A hinged door of a fixture (the microwave's) as the experts see it: hinge, leaf and how it shuts."""

    def __init__(self, env, fixture: str) -> None:
        sim = env.sim
        model = sim.model
        joints = [j for j in range(model.njnt) if (model.joint_id2name(j) or "").startswith(f"{fixture}_")]
        hinges = [j for j in joints if int(model.jnt_type[j]) == mujoco.mjtJoint.mjJNT_HINGE]
        if not hinges:
            raise ValueError(f"{fixture!r} has no hinged door")
        self.env, self.joint = env, hinges[0]
        self.body = int(model.jnt_bodyid[self.joint])
        leaf = max(solid_geoms(sim, self.body), key=lambda g: float(np.prod(model.geom_size[g][:2])))
        self.leaf = leaf
        self.closed = float(
            env.get_object(fixture).object_properties["articulation"]["default_close_ranges"][1]
        )

    @property
    def angle(self) -> float:
        sim = self.env.sim
        return float(sim.data.qpos[sim.model.jnt_qposadr[self.joint]])

    @property
    def hinge(self) -> np.ndarray:
        return np.array(self.env.sim.data.xanchor[self.joint])

    @property
    def sign(self) -> float:
        """+1 where a larger joint angle turns the door anticlockwise seen from above."""
        return float(np.sign(self.env.sim.data.xaxis[self.joint][2]) or 1.0)

    def leaf_box(self) -> tuple[np.ndarray, np.ndarray]:
        return world_box(self.env.sim, [self.leaf])

    def turned(self, v: np.ndarray, angle: float | None) -> np.ndarray:
        """`v` (xy) turned with the door from now to joint `angle` (None: now)."""
        if angle is None:
            return v
        turn = self.sign * (angle - self.angle)
        c, s = np.cos(turn), np.sin(turn)
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])

    def direction(self, angle: float | None = None) -> np.ndarray:
        """Unit vector (xy) along the door, away from the hinge, now or at joint `angle`."""
        sim = self.env.sim
        axis = sim.data.geom_xmat[self.leaf].reshape(3, 3)[:2, 0]
        axis = axis / np.linalg.norm(axis)
        if axis @ (sim.data.geom_xpos[self.leaf][:2] - self.hinge[:2]) < 0:
            axis = -axis
        return self.turned(axis, angle)

    def centre(self, angle: float | None = None) -> np.ndarray:
        """The door leaf's centre (xy) now or at joint `angle`."""
        arm = self.env.sim.data.geom_xpos[self.leaf][:2] - self.hinge[:2]
        return self.hinge[:2] + self.turned(arm, angle)

    def moving(self, towards: float, angle: float | None = None) -> np.ndarray:
        """The way the door's face moves (xy, perpendicular to it) as it swings towards joint `towards`."""
        d = self.direction(angle)
        way = np.sign(towards - self.angle) or 1.0
        return way * self.sign * np.array([-d[1], d[0]])

    @property
    def length(self) -> float:
        sim = self.env.sim
        return 2.0 * float(sim.model.geom_size[self.leaf][0])

    @property
    def thickness(self) -> float:
        sim = self.env.sim
        return 2.0 * float(sim.model.geom_size[self.leaf][1])


class SwingDoor(Skill):
    """approach (above the door's face on the side it is pushed from) -> lower (fingertips down the face,
    the hand above the door's top) -> push (round the hinge, the push point leading the door) -> back.

    The fingers press the door near its top edge, partway out along it (its handle stands out near the free
    end). Shutting, the door is pushed against its stop, since LIBERO counts it shut within 0.005 rad;
    `to` None shuts it, else it is swung to that joint angle (wider open, out of the way)."""

    lead = 0.3  # rad the push point runs ahead of the door

    def __init__(self, rng, noise, fixture: str, to: float | None = None) -> None:
        super().__init__(rng, noise)
        self.fixture, self.to = fixture, to

    def plan(self, env, obs: dict) -> None:
        self.door = Door(env, self.fixture)
        self.goal_angle = self.door.closed if self.to is None else self.to
        self.tolerance = 0.003 if self.to is None else 0.03
        self.begin("approach")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.radius = float(self.rng.uniform(0.5, 0.66)) * self.door.length
        self.overlap = float(self.rng.uniform(0.022, 0.03))  # m of finger below the door's top
        self.above = float(self.rng.uniform(0.05, 0.08))
        self.back_steps = 8 + min(self.pause(), 4)
        self.overshoot = float(self.rng.uniform(0.03, 0.06))

    def push_point(self, angle: float, press: float) -> np.ndarray:
        """On the door's outer face at `angle`, `press` (m) beyond its surface, at the push height."""
        door = self.door
        d, out = door.direction(angle), -door.moving(self.goal_angle, angle)
        top = door.leaf_box()[1][2]
        z = top - self.overlap + FINGER_DROP
        along = self.radius - 0.5 * door.length
        xy = door.centre(angle) + along * d + (0.5 * door.thickness + 0.012 - press) * out
        return np.append(xy, z)

    def step(self, env, obs: dict) -> np.ndarray:
        eef, door = obs["robot0_eef_pos"], self.door
        yaw = wrist_safe_yaw(env, gripper_yaw(env), angle_of(door.direction()))
        rot = rotate_towards(env, top_down(yaw), self.speed)
        start = self.push_point(door.angle, -0.02)
        if self.phase == "approach":
            above = start + np.array([0.0, 0.0, self.above])
            ready = within(eef, above, 0.03) and yaw_error(env, yaw) < 0.15
            return self.go(eef, above, CLOSE, rot, until=ready, then="lower")
        if self.phase == "lower":
            return self.go(eef, start, CLOSE, rot, until=within(eef, start, 0.012), then="push")
        if self.phase == "push":
            left = self.goal_angle - door.angle
            ahead = door.angle + np.sign(left) * min(self.lead, abs(left) + self.overshoot)
            done = abs(left) < self.tolerance or self.steps_in_phase > 120
            return self.go(eef, self.push_point(ahead, 0.01), CLOSE, rot, until=done, then="back")
        if self.steps_in_phase >= self.back_steps:
            self.finished = True
        away = self.push_point(door.angle, -0.05) + np.array([0.0, 0.0, self.above])
        return self.move_towards(eef, away, CLOSE, rot)


def handle_grip(env, target: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre of a mug's handle bar, the unit way (xy) from it to the cup's centre, the bar's half depth
    that way): the bar is the geom standing farthest out from the cup's rim."""
    sim = env.sim
    boxes = [world_box(sim, [g]) for g in body_geoms(sim, root_body(env, target))]
    top = max(hi[2] for _, hi in boxes)
    cup = np.mean([(lo + hi)[:2] / 2 for lo, hi in boxes if hi[2] > top - 0.005], axis=0)
    lo, hi = max(boxes, key=lambda b: float(np.linalg.norm((b[0] + b[1])[:2] / 2 - cup)))
    grip = (lo + hi) / 2
    inward = (cup - grip[:2]) / np.linalg.norm(cup - grip[:2])
    return grip, inward, 0.5 * float(np.abs(hi - lo)[:2] @ np.abs(inward))


class IntoMicrowave(Skill):
    """orient (high above, the hand pitched towards the mug) -> hover (behind the mug's handle) -> reach
    (along the fingers onto the handle's outer bar) -> close -> lift (the mug's bottom above the microwave's floor) -> carry (level, in
    through the mouth) -> lower (onto the floor) -> release -> out (back the way in) -> up, then done.

    A hand pointing down cannot follow the mug in: the cavity is 14 cm tall for a 10 cm mug and the hand
    stands 12 cm above its grip. Pitched well over and holding the handle, which faces the door, the hand
    stays outside the mouth while the whole mug, handle included, goes in past the door's line."""

    pitch_range = (1.05, 1.2)  # rad off vertical: the hand wholly behind the fingers' line
    inside = (0.006, 0.01)  # m the handle's outer face goes in past the door's line

    def __init__(self, rng, noise, move: Move, fixture: str) -> None:
        super().__init__(rng, noise)
        self.move, self.fixture = move, fixture

    def plan(self, env, obs: dict) -> None:
        sim = env.sim
        self.body = sim.model.body_name2id(root_body(env, self.move.target))
        self.geoms = body_geoms(sim, root_body(env, self.move.target))
        grip, inward, half_depth = handle_grip(env, self.move.target)
        rot = sim.data.body_xmat[self.body].reshape(3, 3)
        self.local_grip = rot.T @ (grip - sim.data.body_xpos[self.body])
        self.begin("orient")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.yaw, self.pitch = nearer_pitched(
            env, angle_of(inward) - np.pi / 2, float(self.rng.uniform(*self.pitch_range))
        )
        self.hover_distance = float(self.rng.uniform(0.05, 0.08))
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 6 + min(self.pause(), 3)
        self.clear_floor = float(self.rng.uniform(0.015, 0.025))
        door = Door(env, self.fixture)
        shut = door.direction(door.closed)
        region = place_position(env, self.move.place)
        into = np.array([-shut[1], shut[0]])
        into = into if into @ (region[:2] - door.hinge[:2]) > 0 else -into
        mouth = door.hinge[:2] + 0.5 * door.length * shut
        depth = float(self.rng.uniform(*self.inside)) + half_depth  # the site sits mid-bar
        lateral = self.rng.normal(0.0, 0.003) * shut
        self.into = into
        self.floor = surface_below(env, np.append(region[:2], region[2]), self.body)
        self.final = mouth + lateral + depth * into  # where the grip point ends, xy

    def grip_point(self, env) -> np.ndarray:
        sim = env.sim
        rot = sim.data.body_xmat[self.body].reshape(3, 3)
        return sim.data.body_xpos[self.body] + rot @ self.local_grip

    def bottom(self, env) -> float:
        return float(min(world_box(env.sim, [g])[0][2] for g in self.geoms))

    def step(self, env, obs: dict) -> np.ndarray:
        eef = obs["robot0_eef_pos"]
        pitched = pointing(self.yaw, self.pitch)
        rot = rotate_towards(env, pitched, self.speed)
        grip = self.grip_point(env)
        ahead = grip - self.hover_distance * pitched[:, 2]
        if self.phase == "orient":  # turned over high above the handle, clear of the mug
            above = ahead + np.array([0.0, 0.0, 0.12])
            if yaw_error(env, self.yaw, 2 * np.pi) > 0.3 and rotation_error(env, pitched) > 0.3:
                rot = rotate_towards(env, top_down(turning_yaw(env, self.yaw)), self.speed)
            ready = within(eef, above, 0.03) and rotation_error(env, pitched) < 0.1
            return self.go(eef, above, OPEN, rot, until=ready, then="hover")
        if self.phase == "hover":
            return self.go(eef, ahead, OPEN, rot, until=within(eef, ahead, 0.012), then="reach")
        if self.phase == "reach":
            return self.reach_or_retry(
                env, obs, eef, grip, rot, arrived=within(eef, grip, 0.008), then="close", timeout=40
            )
        if self.phase == "close":
            return self.hold(eef, CLOSE, rot, self.close_steps, then="lift")
        if np.linalg.norm(eef - grip) > 0.04 and self.phase in ("lift", "carry", "lower"):
            return self.start_over(env, obs, eef, rot)  # the mug got away
        carry_z = self.floor + self.clear_floor + (eef[2] - self.bottom(env))
        if self.phase == "lift":
            return self.rise(eef, carry_z, rot, margin=0.01, then="carry")
        final = np.append(self.final + (eef - grip)[:2], carry_z)
        if self.phase == "carry":
            there = within(eef[:2], final[:2], 0.008) or (
                self.steps_in_phase > 50 and within(eef, final, 0.02)
            )
            return self.go(eef, final, CLOSE, rot, until=there, then="lower")
        if self.phase == "lower":
            rest = self.floor + 0.004
            target = np.append(final[:2], eef[2] - (self.bottom(env) - rest))
            arrived = self.bottom(env) < rest + 0.003 or self.steps_in_phase > 30
            return self.go(eef, target, CLOSE, rot, until=arrived, then="release")
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="out")
        if self.phase == "out":
            back = np.append(self.final - 0.1 * self.into, eef[2])
            return self.go(eef, back, OPEN, rot, until=within(eef[:2], back[:2], 0.02), then="up")
        if self.steps_in_phase >= 6:
            self.finished = True
        return self.move_towards(eef, eef + np.array([0.0, 0.0, 0.05]), OPEN, rot)


# where a mug is set down to be gripped afresh: in front of the microwave's mouth, off its middle away from
# the hinge (the door swung wide stands beyond the hinge)
STAGING, STAGING_ASIDE = 0.16, 0.03
DOOR_WIDE = (-1.95, -1.85)  # rad: a door open less than WIDE_ENOUGH is swung this far, out of the way
WIDE_ENOUGH = -1.65


def microwave_skills(env, rng, noise, move: Move, host: str) -> list[Skill]:
    """Into the microwave by the handle; a door left half open (its leaf in the way of the hand) is first
    swung wide, and where the pitched hand would meet a neighbour at the mug (the other mug stands behind it
    in some starts), the mug is first set down in front of the mouth by its rim."""
    grip, inward, _ = handle_grip(env, move.target)
    yaw = angle_of(inward) - np.pi / 2
    solids = scene_solids(env, {move.target, host})  # the door is swung out of the way first
    skills: list[Skill] = []
    if Door(env, host).angle > WIDE_ENOUGH:
        skills.append(SwingDoor(rng, noise, host, to=float(rng.uniform(*DOOR_WIDE))))
    if any(hand_hits(solids, grip, pointing(yaw, p)) for p in IntoMicrowave.pitch_range):
        door = Door(env, host)
        shut = door.direction(door.closed)
        into = np.array([-shut[1], shut[0]])
        into = into if into @ (place_position(env, move.place)[:2] - door.hinge[:2]) > 0 else -into
        spot = door.hinge[:2] + (0.5 * door.length + STAGING_ASIDE) * shut - STAGING * into
        skills.append(PickPlace(rng, noise, Move(move.target, "", spot=(float(spot[0]), float(spot[1])))))
    return [*skills, IntoMicrowave(rng, noise, move, host)]
