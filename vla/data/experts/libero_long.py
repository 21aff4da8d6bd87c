"""LIBERO-10 (LIBERO-Long): two subtasks chained in one scene, planned from the task's BDDL goal.

The goal's predicates become skills run one after the other: `Turnon` first (the knob is turned before
the pot goes on the burner), then every `On` / `In` as a pick-and-place, then `Close` (the drawer or the
door is shut on what went in). A predicate that already holds at the start is skipped (LIBERO-10's
second stove task starts with the stove on). Every skill is a phased expert steering by the simulator's
poses and collision boxes, drawing its speeds, pauses and jitter from the episode's generator; it is done
once it has let go and backed off, and the next one plans from the scene as it is then.

- Pick-and-place grasps by the object's kind: bowls and mugs by the rim (a wall segment facing the robot,
  away from a mug's handle), moka pots by the handle, boxes, cans and the book from above across their
  narrow side. Two objects bound for one place (the basket, the burner) are set down side by side.
  The object is lowered until it rests on what is under it (a ray cast from the drop point) or the hand
  is about to touch the place's walls (the basket's rim, the caddy's dividers): it is let go there.
- Knob: the stove's knob is gripped across its ridge and twisted about its axis past the on position.
- Drawer: the open drawer is pushed shut by its front, fingers leading, the hand pitched back so that it
  clears the cabinet's face.
- Microwave: a door left half open is first swung wide; the mug is gripped by its handle with the hand
  pitched well over (a hand pointing down cannot follow it into the 14 cm cavity), set down in front of
  the mouth first where the other mug stands in the way of that hand, carried in and let go, and the door
  is swung shut by pushing its top edge along its arc.

Grasps are chosen against the scene's collision geometry (oriented boxes of every geom): of the grip points
and yaws that fit the object, the one whose hand meets the fewest neighbours where it grips and where it
sets the object down. Starts are LIBERO's sampled placements (seeds >= 0), never an official init state.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from vla.data.experts.base import CLOSE, OPEN, ExpertNoise, ScriptedExpert, register_expert
from vla.data.experts.geometry import (
    eef_rotation,
    gripper_yaw,
    nearest_yaw,
    rotate_towards,
    top_down,
    within,
    yaw_error,
)
from vla.data.experts.libero import body_geoms, narrow_yaw, owner, world_box, wrist_safe_yaw
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert
from vla.envs.libero import task_goal
from vla.envs.libero_bddl import Predicate
from vla.envs.libero_tasks import LIBERO_TASKS

RIM_GRASPED = ("akita_black_bowl", "porcelain_mug", "white_yellow_mug", "red_coffee_mug")
HANDLE_GEOM = {"moka_pot": "g14"}  # the handle's vertical bar: gripped across its thickness
# how far below its top an object is gripped across (m; 3 cm else): the book near its top edge, so that it
# goes down into the caddy's compartment before the hand meets the compartment's walls
GRASP_DEPTH = {"black_book": 0.024}


def category(instance: str) -> str:
    """`moka_pot_2` -> `moka_pot`: the BDDL instance's kind."""
    return re.sub(r"_\d+$", "", instance)


def place_position(env, place: str) -> np.ndarray:
    """Where a BDDL place is now: a region's site, else the object's or fixture's body."""
    if place in env.object_sites_dict:
        return np.array(env.sim.data.get_site_xpos(place))
    models = {**env.fixtures_dict, **env.objects_dict}
    if place not in models:
        raise ValueError(f"{place!r} is neither a region site nor an object of this scene")
    return np.array(env.sim.data.body_xpos[env.sim.model.body_name2id(models[place].root_body)])


def root_body(env, name: str) -> str:
    return {**env.fixtures_dict, **env.objects_dict}[name].root_body


def place_owner(env, place: str) -> str | None:
    """The object or fixture a BDDL place belongs to; None for a region of the table (never in the way)."""
    instances = {**env.fixtures_dict, **env.objects_dict}
    try:
        name = owner(place, instances)
    except ValueError:
        return None
    return None if "table" in name else name


# the Panda hand about the grip site (its collision meshes): half its length along the closing axis and half
# its thickness across, its lowest point above the site, and how far the fingertips reach below the site
HAND_HALF = (0.104, 0.032)
HAND_LIFT = 0.031
FINGER_DROP = 0.009


def obstacle_boxes(env, skip: set[str]) -> np.ndarray:
    """[n, 6] world boxes (low xyz, high xyz) of every collision geom of the scene's objects and fixtures
    but those in `skip` and the tables."""
    sim, boxes = env.sim, []
    for name, model in {**env.fixtures_dict, **env.objects_dict}.items():
        if name in skip or "table" in name:
            continue
        for g in subtree_solids(sim, model.root_body):
            low, high = world_box(sim, [g])
            boxes.append(np.concatenate([low, high]))
    return np.array(boxes).reshape(-1, 6)


def subtree_solids(sim, root: str) -> list[int]:
    """The geoms of a body and the bodies below it that anything collides with: by type or by affinity
    (the microwave's walls collide by affinity alone)."""
    model = sim.model
    bodies = {model.body_name2id(root)}
    for b in range(model.nbody):
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] in bodies and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def _box_points(low, high, n: int = 5) -> np.ndarray:
    axes = [np.linspace(a, b, n) for a, b in zip(low, high, strict=True)]
    return np.stack(np.meshgrid(*axes), axis=-1).reshape(-1, 3)


# the hand, the last link and the open fingers as points in the grip site's frame (x: the closing axis,
# z: out of the fingers), from their collision meshes
HAND_POINTS = np.concatenate(
    [
        _box_points((-0.104, -0.032, -0.123), (0.104, 0.032, -0.031)),
        _box_points((-0.088, -0.044, -0.152), (0.054, 0.044, -0.097)),
        _box_points((-0.065, -0.01, -0.031), (-0.039, 0.01, 0.009), 3),
        _box_points((0.039, -0.01, -0.031), (0.065, 0.01, 0.009), 3),
    ]
)


@dataclass(frozen=True)
class Solids:
    """The scene's collision geoms as oriented boxes (centre, rotation, half sizes): a door swung half
    open fills a world-axis box far larger than itself."""

    centres: np.ndarray  # [n, 3]
    rotations: np.ndarray  # [n, 3, 3]
    halves: np.ndarray  # [n, 3]

    def hits(self, points: np.ndarray, margin: float = 0.008) -> int:
        """How many of `points` [m, 3] lie within `margin` of a box."""
        if len(self.centres) == 0:
            return 0
        local = np.einsum("nji,mnj->mni", self.rotations, points[:, None, :] - self.centres[None])
        inside = np.all(np.abs(local) < self.halves[None] + margin, axis=2)
        return int(np.any(inside, axis=1).sum())


def scene_solids(env, skip: set[str]) -> Solids:
    """Every collision geom of the scene's objects and fixtures but those in `skip` and the tables."""
    sim, centres, rotations, halves = env.sim, [], [], []
    for name, model in {**env.fixtures_dict, **env.objects_dict}.items():
        if name in skip or "table" in name:
            continue
        for g in subtree_solids(sim, model.root_body):
            rot = sim.data.geom_xmat[g].reshape(3, 3)
            centres.append(sim.data.geom_xpos[g] + rot @ sim.model.geom_aabb[g][:3])
            rotations.append(rot)
            halves.append(sim.model.geom_aabb[g][3:])
    return Solids(
        np.array(centres).reshape(-1, 3),
        np.array(rotations).reshape(-1, 3, 3),
        np.array(halves).reshape(-1, 3),
    )


def hand_hits(solids: Solids, grip: np.ndarray, rot: np.ndarray) -> int:
    """How much of the open hand, the grip site at `grip` turned `rot`, meets the scene."""
    return solids.hits(grip + HAND_POINTS @ rot.T)


def swept_top(boxes: np.ndarray, a: np.ndarray, b: np.ndarray, half: float) -> float:
    """The top of the highest box within `half` (m, horizontally) of the segment a -> b (xy); 0 if none."""
    if len(boxes) == 0:
        return 0.0
    n = int(np.ceil(np.linalg.norm(np.asarray(b[:2]) - a[:2]) / 0.01)) + 2
    points = np.linspace(a[:2], b[:2], n)
    near = (points[:, None, 0] > boxes[None, :, 0] - half) & (points[:, None, 0] < boxes[None, :, 3] + half)
    near &= (points[:, None, 1] > boxes[None, :, 1] - half) & (points[:, None, 1] < boxes[None, :, 4] + half)
    hit = np.any(near, axis=0)
    return float(boxes[hit, 5].max()) if hit.any() else 0.0


def span_across(sim, geoms: list[int], yaw: float) -> float:
    """The object's width along the horizontal direction `yaw` (its largest geom's box): what the fingers span."""
    g = max(geoms, key=lambda i: float(np.prod(sim.model.geom_aabb[i][3:])))
    rot, half = sim.data.geom_xmat[g].reshape(3, 3), sim.model.geom_aabb[g][3:]
    u = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    return float(2 * np.sum(half * np.abs(rot.T @ u)))


def gripper_geoms(env) -> list[int]:
    """The collision geoms of the hand and the fingers."""
    robot = env.robots[0]
    return body_geoms(env.sim, robot.gripper[robot.arms[0]].root_body)


def surface_below(env, point: np.ndarray, exclude_body: int) -> float:
    """Height of the first surface straight below `point` (the gripper and `exclude_body` not counted)."""
    sim = env.sim
    model, data = sim.model._model, sim.data._data
    hand = set(gripper_geoms(env))
    start = np.array(point, dtype=np.float64)
    geom = np.zeros(1, dtype=np.int32)
    for _ in range(4):  # step past the gripper's own geoms
        distance = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), None, 1, exclude_body, geom)
        if distance < 0:
            return float(point[2]) - 1.0
        if int(geom[0]) not in hand:
            return float(start[2] - distance)
        start = start - np.array([0.0, 0.0, distance + 1e-4])
    return float(start[2])


def nearer_pitched(env, yaw: float, pitch: float) -> tuple[float, float]:
    """Of the two grips that point the fingers the same way, (yaw, pitch) and (yaw + pi, -pitch) (the hand
    turned a half-turn about its fingers), the one nearer the hand's orientation now."""
    twins = [(yaw, pitch), (yaw + np.pi, -pitch)]
    return min(twins, key=lambda t: rotation_error(env, pointing(*t)))


DRAWER_FRONT = 0.023  # m: how far in front of a drawer region's centre things are set in the drawer


def drawer_joint(env, place: str) -> int | None:
    """The slide joint a region moves with (a drawer's); None for any other place (a basket's region moves
    with the basket's free joint)."""
    site = env.object_sites_dict.get(place) if place else None
    model = env.sim.model
    for name in getattr(site, "joints", None) or []:
        joint = model.joint_name2id(name)
        if int(model.jnt_type[joint]) == mujoco.mjtJoint.mjJNT_SLIDE:
            return joint
    return None


def drawer_front_shift(env, place: str) -> np.ndarray:
    """For a drawer's region, the shift (world xy) towards the drawer's front: the open part of a drawer
    lies in front of the region's centre, clear of the drawer and handles above it."""
    joint = drawer_joint(env, place)
    if joint is None:
        return np.zeros(2)
    axis = np.array(env.sim.data.xaxis[joint])[:2]
    return -DRAWER_FRONT * axis / np.linalg.norm(axis)


def region_narrow_yaw(env, place: str) -> tuple[float, float] | None:
    """(world yaw, half width) of a region site's narrow horizontal side; None for an object's place."""
    site = env.object_sites_dict.get(place)
    if site is None or getattr(site, "size", None) is None:
        return None
    mat = np.array(env.sim.data.get_site_xmat(place)).reshape(3, 3)
    half = np.asarray(site.size, dtype=float)
    flat = [i for i in range(3) if abs(mat[2, i]) < 0.7]
    narrow = min(flat, key=lambda i: half[i])
    return angle_of(mat[:2, narrow]), float(half[narrow])


def pointing(yaw: float, pitch: float) -> np.ndarray:
    """Grip-site rotation with the fingers closing along world `yaw`, pointing down and tilted by `pitch`
    (radians) towards the horizontal direction `yaw + pi/2` (the fingers lead a push that way)."""
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    z = np.cos(pitch) * np.array([0.0, 0.0, -1.0]) + np.sin(pitch) * side
    return np.column_stack([x, np.cross(z, x), z])


def angle_of(v: np.ndarray) -> float:
    return float(np.arctan2(v[1], v[0]))


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


WRIST_LIMIT = 2.75  # rad: the Panda's last joint stops at +-2.897; a turn keeps short of it


def turning_yaw(env, target: float, step: float = 0.5) -> float:
    """The next yaw on the way to `target` (exact, not modulo pi: a pitched hand has a front), turning the way
    that keeps the last joint off its stops (a top-down turn moves it by about minus the yaw change)."""
    current = gripper_yaw(env)
    wrist = float(env.robots[0]._joint_positions[-1])
    short = wrap(target - current)
    ways = [short, short - 2 * np.pi * np.sign(short)]
    fine = [d for d in ways if abs(wrist - d) < WRIST_LIMIT] or [min(ways, key=lambda d: abs(wrist - d))]
    delta = min(fine, key=abs)
    return current + float(np.clip(delta, -step, step))


@dataclass(frozen=True)
class Move:
    """One pick-and-place of a goal: `target` into or onto `place`, set down `slot` (m, world xy) off the
    place's centre where two objects share it."""

    target: str
    place: str
    slot: tuple[float, float] = (0.0, 0.0)
    spot: tuple[float, float] | None = None  # a point of the table (world xy) instead of a BDDL place


class Skill(PhasedExpert):
    """A phased expert that ends: `finished` once it has let go and backed off."""

    speed_range = (0.8, 1.0)
    position_gain = 2.0
    finished = False

    def __init__(self, rng: np.random.Generator, noise: ExpertNoise | None = None) -> None:
        super().__init__(rng, noise)
        self.finished = False

    def finish_after_retreat(self, eef: np.ndarray, rot, steps: int) -> np.ndarray:
        """Back off straight up; done after `steps` steps of it."""
        if self.phase == "retreat" and self.steps_in_phase >= steps:
            self.finished = True
        return self.retreat(eef, rot)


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


class LongExpert(ScriptedExpert):
    """The goal's skills in order; each plans when the one before it is done. Once all are done and the
    goal still fails (a pot tipped off the burner, an item bounced out of the basket), the goal is planned
    again from the scene as it is, at most `max_replans` times, unless a door or drawer is already shut on
    it (what went in cannot be fetched out)."""

    task = ""
    max_replans = 2
    settle_steps = (3, 25)  # steps still before planning: at least, at most
    settled_motion = 0.001  # m per step: the scene is still once no object moves more

    def plan(self, env, obs: dict) -> None:
        """Nothing planned yet: some starts drop objects from above the table (LIBERO-10's living-room
        cartons), and a plan made while they fall would not see where they land."""
        self.queue: list[Skill] = []
        self.current = None
        self.replans = 0
        self.still, self.last = 0, None

    def settling(self, env) -> bool:
        """Whether to keep waiting for the objects to come to rest."""
        sim = env.sim
        now = np.array(
            [sim.data.body_xpos[sim.model.body_name2id(m.root_body)] for m in env.objects_dict.values()]
        )
        moving = self.last is None or float(np.abs(now - self.last).max()) > self.settled_motion
        self.last, self.still = now, self.still + 1
        return self.still < self.settle_steps[1] and (moving or self.still < self.settle_steps[0])

    def next_skill(self, env, obs: dict) -> None:
        if self.queue:
            self.current = self.queue.pop(0)
            self.current.reset(env, obs)

    def replan(self, env) -> bool:
        """Plan the goal's unmet predicates again; False where that is not to be done."""
        goal = task_goal(self.task)
        shut = any(p.name == "close" and holds(env, p) for p in goal)
        if self.replans >= self.max_replans or shut or env._check_success():
            return False
        self.replans += 1
        self.queue = list(skills_for(self.task, env, self.rng, self.noise))
        return bool(self.queue)

    def act(self, env, obs: dict) -> np.ndarray:
        if self.current is None:
            if self.settling(env):
                return self.move_towards(obs["robot0_eef_pos"], obs["robot0_eef_pos"], OPEN)
            self.queue = list(skills_for(self.task, env, self.rng, self.noise))
            self.next_skill(env, obs)
            if self.current is None:  # nothing to do
                return self.move_towards(obs["robot0_eef_pos"], obs["robot0_eef_pos"], OPEN)
        if self.current.finished and (self.queue or self.replan(env)):
            self.next_skill(env, obs)
        if self.current.finished:  # all done: hold still, open
            return self.move_towards(obs["robot0_eef_pos"], obs["robot0_eef_pos"], OPEN)
        return self.current.act(env, obs)


# where two objects bound for one place go, about its centre (m, world xy), the nearer one to the robot last
# so that the hand never reaches over what it put down: into a basket they fall in close together (anywhere
# inside counts), on a burner they stand side by side
SLOTS = {"in": ((0.015, 0.012), (-0.015, -0.012)), "on": ((0.04, 0.025), (-0.04, -0.025))}


def shared_slots(goal: list[Predicate]) -> list[Move]:
    """The goal's pick-and-places, objects that share a place set down apart."""
    placing = [p for p in goal if p.name in ("on", "in")]
    out = []
    for p in placing:
        mates = [q for q in placing if q.args[1] == p.args[1]]
        slot = SLOTS[p.name][mates.index(p) % 2] if len(mates) > 1 else (0.0, 0.0)
        out.append(Move(p.args[0], p.args[1], slot))
    return out


def skills_for(task: str, env, rng: np.random.Generator, noise: ExpertNoise | None) -> list[Skill]:
    """The goal's predicates that do not hold yet as skills: turn on first, then the pick-and-places,
    then close."""
    goal = list(task_goal(task))
    skills: list[Skill] = []
    for p in goal:
        if p.name == "turnon" and not holds(env, p):
            skills.append(TurnKnob(rng, noise, p.args[0]))
    placed = {p.args[0] for p in goal if p.name in ("on", "in") and holds(env, p)}
    for move in shared_slots(goal):
        if move.target in placed:
            continue
        host = place_owner(env, move.place)
        if host is not None and category(host) == "microwave":
            skills += microwave_skills(env, rng, noise, move, host)
        else:
            skills.append(PickPlace(rng, noise, move))
    for p in goal:
        if p.name == "close" and not holds(env, p):
            skills.append(close_skill(rng, noise, env, p.args[0]))
    unknown = [p for p in goal if p.name not in ("on", "in", "turnon", "close")]
    if unknown:
        raise ValueError(f"{task}: no skill for the goal predicates {unknown}")
    return skills


def holds(env, predicate: Predicate) -> bool:
    """Whether one goal predicate holds now, by LIBERO's own check."""
    from libero.libero.envs.predicates import eval_predicate_fn

    states = [env.object_states_dict[a] for a in predicate.args]
    return bool(eval_predicate_fn(predicate.name, *states))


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


def rotation_error(env, target: np.ndarray) -> float:
    """Angle (rad) between the grip site's orientation and `target`."""
    delta = target @ eef_rotation(env).T
    return float(np.arccos(np.clip((np.trace(delta) - 1) / 2, -1.0, 1.0)))


def close_skill(rng, noise, env, place: str) -> Skill:
    """What shuts `place`: a drawer region is pushed in; the microwave's door is swung to."""
    if drawer_joint(env, place) is not None:
        return PushDrawer(rng, noise, place)
    return SwingDoor(rng, noise, place)


def solid_geoms(sim, body: int) -> list[int]:
    """The geoms of one body that anything collides with (the microwave's collide by affinity alone)."""
    model = sim.model
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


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


def hand_front(pitch: float) -> float:
    """How far ahead of the grip site (m, along the pitch's horizontal direction) the hand reaches; negative:
    behind it. The hand's lowest edge leads; the fingers are ahead of it once pitched enough."""
    half_across, lift = HAND_HALF[1], HAND_LIFT
    return half_across * np.cos(pitch) - lift * abs(np.sin(pitch))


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


def _register(name: str) -> None:
    @register_expert(name)
    class _Expert(LongExpert):
        task = name

    _Expert.__name__ = _Expert.__qualname__ = f"LiberoLongExpert_{name.replace('-', '_')}"


for _name, _task in LIBERO_TASKS.items():
    if _task.suite == "libero_10":
        _register(_name)

__all__ = ["LongExpert", "Move", "PickPlace", "Skill", "eef_rotation", "nearest_yaw"]
