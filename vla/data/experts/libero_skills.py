"""Manipulation skills for LIBERO scenes: the pieces a task expert plans with, one after another.

Each skill is a small phased expert (`PhasedExpert`) that ends: `finished` turns true once its last phase
is done, and the task expert then starts the next one. Skills are parameterised by the BDDL's instance and
region names and read everything from the simulator: poses, the collision geometry (`scene_boxes`), the
fixtures' joints and the regions' sites. None of them reads an official init state or the task's name.

- `PickPlace(target, place)`: grasp an object (a bowl by its rim, a tall one such as a bottle by its top,
  anything else across its narrow side), carry it above everything on the way and lower it onto
  `place` (an object, or a flat region site: a stove's cook region, a cabinet's top, a drawer's inside).
- `MoveDrawer(region, open_to)`: grasp the drawer's handle from the front (the hand level, fingers closing
  vertically: a top-down hand hits the cabinet and the handle above) and pull or push it along its slide.
- `TurnKnob(fixture, to)`: grasp a knob's grip (the stove's) and twist the wrist until its joint is at `to`.
- `Push(target, place)`: slide a flat object over the surface it stands on, the closed fingertips pressed
  on its floor, along a way (`plan_path`) that sweeps it past whatever stands in between.

The moves are a clipped P-controller on the grip site (`ScriptedExpert.move_towards`) with the per-episode
draws (speed, pauses, jitter, action noise) of `ExpertNoise`, so demonstrations vary as a person's do.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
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

GRIPPER_OPENING = 0.075  # m: the widest object the Panda's fingers close across, with a margin
TABLE_TOP = 0.90  # m: LIBERO's table surface, the floor of every height search
ROBOT_PREFIXES = ("robot", "gripper", "mount")
HAND_REACH = 0.11  # m: the hand's half-width along the fingers' closing axis, what a transit sweeps
TRANSIT_CLEARANCE = 0.03  # m the grip site passes above everything under the hand (fingertips: 2 cm)
PRE_CLOSE = 0.02  # m from the grasp where the fingers start closing (they take ~11 steps to shut)


# --- the scene, read from the simulator ------------------------------------------------------------------
def instance(env, name: str):
    """The model object (fixture or object) of a BDDL instance."""
    models = {**env.fixtures_dict, **env.objects_dict}
    if name not in models:
        raise ValueError(f"the scene has no instance {name!r} (instances: {sorted(models)})")
    return models[name]


def body_id(env, name: str) -> int:
    return env.sim.model.body_name2id(instance(env, name).root_body)


def position(env, name: str) -> np.ndarray:
    """World position of an instance's root body (LIBERO's own reference point for its predicates)."""
    return np.array(env.sim.data.body_xpos[body_id(env, name)])


def instance_geoms(env, name: str) -> list[int]:
    return body_geoms(env.sim, instance(env, name).root_body)


def instance_box(env, name: str) -> tuple[np.ndarray, np.ndarray]:
    return world_box(env.sim, instance_geoms(env, name))


def scene_geoms(sim) -> np.ndarray:
    """Every colliding geom that is not the robot's: what a carried object or the hand can hit."""
    model = sim.model
    keep = []
    for g in range(model.ngeom):
        if not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        body = model.body_id2name(model.geom_bodyid[g]) or ""
        if not body.startswith(ROBOT_PREFIXES) and body != "world":
            keep.append(g)
    return np.asarray(keep, dtype=int)


def geom_boxes(sim, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-axis boxes (low and high corners, one row per geom) around the geoms' own boxes."""
    centre, half = sim.model.geom_aabb[geoms, :3], sim.model.geom_aabb[geoms, 3:]
    rot = sim.data.geom_xmat[geoms].reshape(-1, 3, 3)
    middle = sim.data.geom_xpos[geoms] + np.einsum("nij,nj->ni", rot, centre)
    reach = np.einsum("nij,nj->ni", np.abs(rot), half)
    return middle - reach, middle + reach


def scene_boxes(env, exclude: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """The boxes of the scene's geoms, less those of the instances named in `exclude`."""
    geoms = scene_geoms(env.sim)
    skip = {g for name in exclude for g in instance_geoms(env, name)}
    return geom_boxes(env.sim, np.asarray([g for g in geoms if g not in skip], dtype=int))


def height_under(boxes, low_xy: np.ndarray, high_xy: np.ndarray, below: float = np.inf) -> float:
    """The highest top, lower than `below`, of the boxes that overlap the rectangle [low_xy, high_xy]."""
    lows, highs = boxes
    overlap = np.all(lows[:, :2] < high_xy, axis=1) & np.all(highs[:, :2] > low_xy, axis=1)
    tops = highs[overlap & (highs[:, 2] < below), 2]
    return float(max(tops.max(initial=TABLE_TOP), TABLE_TOP))


def swept_height(boxes, start: np.ndarray, end: np.ndarray, half: float) -> float:
    """The highest top along the way of a square footprint (half-width `half`) from `start` to `end` (xy)."""
    steps = max(2, int(np.ceil(np.linalg.norm(end - start) / 0.01)) + 1)
    return max(height_under(boxes, p - half, p + half) for p in np.linspace(start[:2], end[:2], steps))


def clear_of(boxes, points: np.ndarray, half: float, floor: float) -> np.ndarray:
    """For each xy point, whether a square footprint (half-width `half`) there overlaps no box whose top
    is above `floor`."""
    lows, highs = boxes
    tall = highs[:, 2] > floor
    low, high = lows[tall, :2], highs[tall, :2]
    points = np.atleast_2d(points)
    overlap = np.all(low[None] < points[:, None] + half, axis=-1) & np.all(
        high[None] > points[:, None] - half, axis=-1
    )
    return ~overlap.any(axis=1)


def segment_clear(boxes, a: np.ndarray, b: np.ndarray, half: float, floor: float) -> bool:
    steps = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.005)) + 1)
    return bool(clear_of(boxes, np.linspace(a, b, steps), half, floor).all())


def plan_path(
    boxes, start: np.ndarray, goal: np.ndarray, half: float, floor: float, cell: float = 0.01
) -> list[np.ndarray]:
    """Waypoints (xy, the goal last) for sliding a footprint from `start` to `goal` past the boxes standing
    above `floor`: the shortest way on a `cell` grid around the two (8-connected), pulled straight where
    a segment is clear. Where no way is clear, a footprint up to 2 cm narrower is tried; then the straight
    way."""
    for narrower in (0.0, 0.01, 0.02):
        way = grid_path(boxes, start, goal, half - narrower, floor, cell)
        if way is not None:
            return way
    return [np.asarray(goal, dtype=float)]


def grid_path(
    boxes, start: np.ndarray, goal: np.ndarray, half: float, floor: float, cell: float
) -> list[np.ndarray] | None:
    """`plan_path` for one footprint: None where no way is clear (the start and goal cells count as free)."""
    import heapq

    lo = np.minimum(start, goal) - 0.15
    shape = tuple(int(n) for n in np.ceil((np.maximum(start, goal) + 0.15 - lo) / cell) + 1)
    xs, ys = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centres = lo + cell * np.stack([xs.ravel(), ys.ravel()], axis=1)
    free = clear_of(boxes, centres, half + cell / 2, floor).reshape(shape)  # a step between free cells: clear
    first, last = (tuple(np.round((p - lo) / cell).astype(int)) for p in (start, goal))
    free[first] = free[last] = True
    cost, came, queue = {first: 0.0}, {}, [(0.0, first)]
    while queue:
        c, node = heapq.heappop(queue)
        if node == last:
            break
        if c > cost[node]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nxt = (node[0] + dx, node[1] + dy)
                if (dx or dy) and 0 <= nxt[0] < shape[0] and 0 <= nxt[1] < shape[1] and free[nxt]:
                    step = c + (1.4142 if dx and dy else 1.0)
                    if step < cost.get(nxt, np.inf):
                        cost[nxt], came[nxt] = step, node
                        heapq.heappush(queue, (step, nxt))
    if last not in came and last != first:
        return None
    cells = [last]
    while cells[-1] != first:
        cells.append(came[cells[-1]])
    path = [np.asarray(start, dtype=float)] + [lo + cell * np.array(n) for n in reversed(cells[1:-1])]
    path.append(np.asarray(goal, dtype=float))
    waypoints, here = [], 0
    while here < len(path) - 1:  # the farthest point a clear straight segment reaches, in turn
        reach = next(
            j
            for j in range(len(path) - 1, here, -1)
            if j == here + 1 or segment_clear(boxes, path[here], path[j], half, floor)
        )
        waypoints.append(path[reach])
        here = reach
    return waypoints


# the Panda hand's collision hull in the grip site's frame (x: the fingers' closing axis, z: pointing out of
# the fingers): a box from 3.1 to 12.3 cm behind the grip site, 21 cm along the closing axis, 6.6 cm across
HAND_CENTRE = np.array([0.0, 0.0, -0.077])
HAND_HALF = np.array([0.105, 0.033, 0.046])
# and the open fingers: 3.9 to 6.5 cm either side of it, from 4.4 cm behind to 0.9 cm beyond it
FINGER_CENTRES = (np.array([0.052, 0.0, -0.0175]), np.array([-0.052, 0.0, -0.0175]))
FINGER_HALF = np.array([0.013, 0.01, 0.0265])


def box_hits(boxes, centre: np.ndarray, rot: np.ndarray, half: np.ndarray) -> bool:
    """Whether an oriented box (world `centre`, axes the columns of `rot`, `half` sizes) overlaps any of the
    world-axis boxes: the separating axis test, each box at once."""
    lows, highs = boxes
    if len(lows) == 0:
        return False
    centres, halves = (lows + highs) / 2, (highs - lows) / 2
    axes = [*np.eye(3), *rot.T]
    axes += [np.cross(e, a) for e in np.eye(3) for a in rot.T]
    apart = np.zeros(len(lows), dtype=bool)
    for axis in axes:
        if np.linalg.norm(axis) < 1e-6:
            continue
        box_reach = np.abs(axis) @ halves.T
        own_reach = float(np.abs(rot.T @ axis) @ half)
        apart |= np.abs((centres - centre) @ axis) > box_reach + own_reach
    return bool((~apart).any())


def hand_hits(boxes, eef: np.ndarray, rot: np.ndarray, fingers: bool = False) -> bool:
    """Whether the hand, its grip site at `eef` turned by `rot`, overlaps any of the boxes; with `fingers`,
    the open fingers too."""
    eef = np.asarray(eef)
    if box_hits(boxes, eef + rot @ HAND_CENTRE, rot, HAND_HALF):
        return True
    return fingers and any(box_hits(boxes, eef + rot @ c, rot, FINGER_HALF) for c in FINGER_CENTRES)


def shifted(boxes, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lows, highs = boxes
    return lows + offset, highs + offset


def joined(*box_sets) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([b[0] for b in box_sets]), np.concatenate([b[1] for b in box_sets])


def site_frame(env, site: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, rotation, half size) of a region's site."""
    sim = env.sim
    if site not in env.object_sites_dict:
        raise ValueError(f"the scene has no region site {site!r} (sites: {sorted(env.object_sites_dict)})")
    centre = np.array(sim.data.get_site_xpos(site))
    rot = np.array(sim.data.get_site_xmat(site)).reshape(3, 3)
    return centre, rot, np.asarray(env.object_sites_dict[site].size, dtype=float)


def region_half_extent(env, site: str) -> np.ndarray:
    """The world-axis half extents of a region (as LIBERO's `in_box` reads them)."""
    _, rot, half = site_frame(env, site)
    return np.abs(rot) @ half


def pointing(direction: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """A grip rotation: fingers pointing along `direction`, closing along `closing` (made orthogonal)."""
    z = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    x = np.asarray(closing, dtype=float) - np.dot(closing, z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def upright_yaw(env) -> float:
    """The yaw the closing axis would have after the least turn that points the fingers straight down:
    `gripper_yaw` for a top-down grip, and still defined for a level one (a drawer's), whose closing axis
    may stand vertical. What a skill starting from any pose plans its wrist turn from."""
    rot = eef_rotation(env)
    axis = np.cross(rot[:, 2], [0.0, 0.0, -1.0])
    sin, cos = float(np.linalg.norm(axis)), float(-rot[2, 2])
    if sin < 1e-6:
        return float(np.arctan2(rot[1, 0], rot[0, 0]))
    k = axis / sin
    angle = np.arctan2(sin, cos)
    x = rot[:, 0]
    turned = x * np.cos(angle) + np.cross(k, x) * np.sin(angle) + k * np.dot(k, x) * (1 - np.cos(angle))
    return float(np.arctan2(turned[1], turned[0]))


def rotation_error(env, target: np.ndarray) -> float:
    """The angle (rad) between the grip's rotation and `target`."""
    relative = target @ eef_rotation(env).T
    return float(np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)))


def joint_qpos(env, joint: str) -> float:
    return float(env.sim.data.get_joint_qpos(joint))


def grasp_point_drift(env, name: str, eef: np.ndarray, local: np.ndarray) -> float:
    """How far the grip site is from where it held the object (`local`: the grip in the object's frame):
    the object slipped or fell when this grows."""
    sim = env.sim
    body = body_id(env, name)
    held = sim.data.body_xpos[body] + sim.data.body_xmat[body].reshape(3, 3) @ local
    return float(np.linalg.norm(held - eef))


def in_object_frame(env, name: str, point: np.ndarray) -> np.ndarray:
    sim = env.sim
    body = body_id(env, name)
    return sim.data.body_xmat[body].reshape(3, 3).T @ (np.asarray(point) - sim.data.body_xpos[body])


def drawer_bodies(env, joint: str) -> list[int]:
    """The body a drawer's slide joint moves and every body below it."""
    model = env.sim.model
    bodies = {int(model.jnt_bodyid[model.joint_name2id(joint)])}
    for b in range(model.nbody):
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return sorted(bodies)


def opened_drawer_boxes(env, region: str, out: float) -> tuple[np.ndarray, np.ndarray]:
    """The boxes of a drawer's geoms where they will be once it is `out` metres out (`MoveDrawer`)."""
    sim = env.sim
    joint = env.object_sites_dict[region].joints[0]
    bodies = set(drawer_bodies(env, joint))
    geoms = np.array([g for g in scene_geoms(sim) if sim.model.geom_bodyid[g] in bodies], dtype=int)
    pull = -np.array(sim.data.xaxis[sim.model.joint_name2id(joint)])
    return shifted(geom_boxes(sim, geoms), pull * (out + joint_qpos(env, joint)))


def overhangs(env, target: str, boxes) -> bool:
    """Whether any of the boxes lies over the object's footprint, above it: lifting it would meet them."""
    low, high = instance_box(env, target)
    lows, highs = boxes
    over = np.all(lows[:, :2] < high[:2], axis=1) & np.all(highs[:, :2] > low[:2], axis=1)
    return bool(np.any(over & (lows[:, 2] > high[2] - 0.005)))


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


def way_down(grasp: np.ndarray, height: float = 0.3) -> list[np.ndarray]:
    """Grip-site poses every 3 cm straight above a grasp: the way in from any transit height."""
    return [grasp + np.array([0.0, 0.0, h]) for h in np.arange(0.0, height + 1e-9, 0.03)]


# --- places: where a carried or pushed object goes ------------------------------------------------------
class Place:
    """Where an object is put: `point(env)` is the xy its reference point goes to, `name` what it rests on
    (excluded from nothing: the carry clears it). Draws are made once, in `draw`."""

    def __init__(self, name: str) -> None:
        self.name = name

    @abstractmethod
    def draw(self, env, rng: np.random.Generator, footprint: float, moved: str) -> None:
        """Choose this episode's spot for `moved`, whose footprint has half-width `footprint`."""

    @abstractmethod
    def point(self, env) -> np.ndarray:
        """The xy the object's reference point goes to, now (a drawer's region moves with the drawer)."""


class OnObject(Place):
    """On another object (a plate, a bowl): LIBERO's `On` wants the two within 3 cm, so near its centre."""

    jitter = 0.006

    def draw(self, env, rng: np.random.Generator, footprint: float, moved: str) -> None:
        self.offset = rng.normal(0.0, self.jitter / 2, 2).clip(-self.jitter, self.jitter)

    def point(self, env) -> np.ndarray:
        return position(env, self.name)[:2] + self.offset


class InRegion(Place):
    """Inside a region's site (its box, as LIBERO's `In` / `under` test the reference point): a spot drawn
    between the region's centre and its edge nearest the robot, kept `margin` inside, where the moved
    object's footprint meets nothing standing on the region's support; fixed to the site (a drawer's
    region moves with the drawer)."""

    candidates = 48

    def __init__(self, name: str, towards_robot: tuple[float, float] = (0.0, 0.5), margin: float = 0.02):
        super().__init__(name)
        self.towards_robot, self.margin = towards_robot, margin

    def draw(self, env, rng: np.random.Generator, footprint: float, moved: str) -> None:
        centre, rot, _ = site_frame(env, self.name)
        reach = np.maximum(region_half_extent(env, self.name)[:2] - self.margin, 0.0)
        base = np.asarray(env.robots[0].base_pos[:2])
        nearest = np.clip(base - centre[:2], -reach, reach)  # the corner of the shrunk box nearest the robot
        half = self.candidates // 2
        spots = np.concatenate(
            [
                rng.uniform(*self.towards_robot, (half, 1)) * nearest + rng.normal(0.0, 0.004, (half, 2)),
                rng.uniform(-1.0, 1.0, (self.candidates - half, 2)) * reach,
            ]
        ).clip(-reach, reach)
        boxes = scene_boxes(env, exclude=(moved,))
        support = height_under(boxes, centre[:2] - 0.01, centre[:2] + 0.01)
        for margin in (0.005, 0.0, -0.01, -0.02):  # the widest clearance any spot has
            clear = clear_of(boxes, centre[:2] + spots, footprint + margin, support + 0.005)
            if clear.any():
                break
        spot = spots[int(np.argmax(clear))]  # the first clear one (the robot's side first); else the first
        self.local = rot.T @ np.append(spot, 0.0)

    def point(self, env) -> np.ndarray:
        centre, rot, _ = site_frame(env, self.name)
        return (centre + rot @ self.local)[:2]


class FreeSpot(Place):
    """A spot on the table near where the moved object stands, out of the way of `avoid` (boxes that will
    be there later, such as an opened drawer): the nearest one where its footprint meets nothing, lies
    2 cm clear of `avoid`'s, and the hand, grasping it from the robot's side there, clears `avoid`. Named
    after what it stands on."""

    def __init__(self, avoid, name: str = "main_table") -> None:
        super().__init__(name)
        self.avoid = avoid

    def draw(self, env, rng: np.random.Generator, footprint: float, moved: str) -> None:
        start = position(env, moved)
        low, high = instance_box(env, moved)
        boxes = scene_boxes(env, exclude=(moved,))
        base = np.asarray(env.robots[0].base_pos)
        grip = np.array([0.0, 0.0, high[2] - start[2] - 0.02])
        for radius in np.arange(0.05, 0.2, 0.01):
            angles = rng.uniform(0.0, 2 * np.pi) + np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
            for angle in angles:
                spot = start[:2] + radius * np.array([np.cos(angle), np.sin(angle)])
                if not 0.3 < np.linalg.norm(spot - base[:2]) < 0.75:
                    continue
                if not clear_of(boxes, spot, footprint + 0.01, float(low[2]) + 0.005)[0]:
                    continue
                if not clear_of(self.avoid, spot, footprint + 0.02, float(low[2]) + 0.005)[0]:
                    continue  # nor under what will be there: it is lifted out later
                towards = np.arctan2(*(base[:2] - spot)[::-1])
                rim = np.append(
                    spot + (footprint - 0.012) * np.array([np.cos(towards), np.sin(towards)]), 0.0
                )
                eef = rim + np.append(np.zeros(2), start[2]) + grip
                lifts = (np.array([0.0, 0.0, h]) for h in (0.0, 0.06))
                if not any(hand_hits(self.avoid, eef + up, top_down(towards)) for up in lifts):
                    self.spot = spot
                    return
        self.spot = start[:2]  # nowhere better: leave it be

    def point(self, env) -> np.ndarray:
        return self.spot


def place_for(env, name: str, **kwargs) -> Place:
    """The place a BDDL goal names: a region site, or an object."""
    if name in env.object_sites_dict:
        return InRegion(name, **kwargs)
    instance(env, name)  # a clear error for an unknown name
    return OnObject(name)


# --- skills -----------------------------------------------------------------------------------------------
class Skill(PhasedExpert):
    """A phased expert that ends. It shares the task expert's generator and noise, so the draws of an
    episode stay in one stream; `reset(env, obs)` starts it (speed, then `plan`)."""

    finished = False
    speed_range = (0.85, 1.0)  # LIBERO's caps leave little room: brisk moves
    position_gain = 2.0
    max_replans = 3  # fresh plans (a missed grasp, a slip) before the skill gives up and reports done

    def reset(self, env, obs: dict) -> None:
        self.replans = -1
        super().reset(env, obs)

    def plan(self, env, obs: dict) -> None:
        self.replans += 1
        if self.replans > self.max_replans:
            self.finished = True
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.draw(env, obs)

    @abstractmethod
    def draw(self, env, obs: dict) -> None:
        """This attempt's random choices and its first phase."""

    def act(self, env, obs: dict) -> np.ndarray:
        self.obs = obs  # the fingers' opening, for `hold`
        return super().act(env, obs)

    def hold(
        self, eef: np.ndarray, gripper: float, rot: np.ndarray | None, steps: int, then: str
    ) -> np.ndarray:
        """Stay where the phase began while the fingers move. Closing ends once they have stopped (on the
        object, or shut) for two steps, then `(steps - 8) // 2` steps more of squeeze (0 or 1): a fixed count
        lets go of a thin wall the fingers reach late (a bowl's, at 3.4 cm of travel each) or waits on a
        thick handle they reach early. Opening takes `steps`."""
        if self.steps_in_phase == 1:
            self.anchor, self.openings, self.squeezed = np.array(eef), [], 0
        opening = float(self.obs["robot0_gripper_qpos"][0] - self.obs["robot0_gripper_qpos"][1])
        self.openings.append(opening)
        if gripper == CLOSE:
            moves = np.abs(np.diff(self.openings[-3:]))
            if self.steps_in_phase >= 4 and len(moves) == 2 and moves.max() < 0.0003:  # stopped, not slowed
                self.squeezed += 1
            done = self.squeezed > max(steps - 8, 0) // 2 or self.steps_in_phase >= 16
        else:
            done = self.steps_in_phase >= steps
        return self.go(eef, self.anchor, gripper, rot, until=done, then=then)

    def finish(self, eef: np.ndarray, rot: np.ndarray | None) -> np.ndarray:
        self.finished = True
        return self.move_towards(eef, eef, OPEN, rot)

    def transit(
        self,
        env,
        eef: np.ndarray,
        destination: np.ndarray,
        gripper: float,
        rot: np.ndarray | None,
        *,
        then: str,
        exclude: tuple[str, ...] = (),
    ) -> np.ndarray:
        """Over to `destination` at a height where the hand clears everything on the way (the instances in
        `exclude` aside): up first where the arm is lower, across, and phase `then` once above it; `then`
        makes the last move down."""
        if self.steps_in_phase == 1:
            boxes = scene_boxes(env, exclude=exclude)
            self.transit_z = swept_height(boxes, eef[:2], destination[:2], HAND_REACH) + TRANSIT_CLEARANCE
        high = max(self.transit_z, float(destination[2]))
        if within(eef[:2], destination[:2], 0.03) or self.transit_z <= destination[2]:
            self.begin(then)
            return self.move_towards(eef, destination, gripper, rot)
        if eef[2] < high - 0.03:  # straight up, drifting at most a centimetre a step towards it
            drift = np.clip(destination[:2] - eef[:2], -0.01, 0.01)
            return self.move_towards(eef, np.append(eef[:2] + drift, high), gripper, rot)
        return self.move_towards(eef, np.append(destination[:2], high), gripper, rot)


class PickPlace(Skill):
    """transit -> hover -> descend -> close -> lift -> over (the place) -> lower -> release -> retreat."""

    hover_tolerance = 0.02
    descend_timeout = 40
    rim_inset = 0.012  # bowl: how far inside the rim's outer edge the fingers close
    clearance = (0.02, 0.05)  # m the object's bottom clears everything on the way by
    top_grasp = 0.022  # tall object: the grip site this far below its top (the hand clears the top)
    slip_tolerance = 0.04  # m the grip may move on the object before it counts as slipped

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
            if descending and within(eef, grasp, PRE_CLOSE):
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


def slope_frame(env, site: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(centre, up-slope, surface normal, along the lip) of an inclined region such as a wine rack's shelf:
    LIBERO's `under` measures a region's height along its site's z axis, which for a shelf's lip strip runs
    up the shelf; the normal is the site's other axis that points up most. Where a box geom of the region's
    owner lies near and within 20 degrees of that normal (the shelf itself), its face sets the normal."""
    centre, rot, _ = site_frame(env, site)
    up_slope = rot[:, 2]
    normal = max((s * rot[:, i] for i in (0, 1) for s in (1.0, -1.0)), key=lambda v: v[2])
    sim = env.sim
    geoms = instance_geoms(env, owner(site, env.fixtures_dict))
    best = None
    for g in geoms:
        axes, half = sim.data.geom_xmat[g].reshape(3, 3), sim.model.geom_size[g]
        thin = int(np.argmin(half))
        face = axes[:, thin] * np.sign(axes[2, thin] or 1.0)
        near = np.linalg.norm(sim.data.geom_xpos[g] - centre) < 0.15
        if near and np.dot(face, normal) > np.cos(np.radians(20)):
            area = float(np.prod(np.delete(half, thin)))
            if best is None or area > best[0]:
                best = (area, face)
    if best is not None:
        normal = best[1]
    up_slope = up_slope - np.dot(up_slope, normal) * normal
    up_slope /= np.linalg.norm(up_slope)
    return centre, up_slope, normal, np.cross(normal, up_slope)


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation by `angle` about the unit `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


class LayOnSlope(PickPlace):
    """A tall object (a bottle) laid on an inclined shelf with its bottom at the region, as on a wine rack:
    grasped from above by its top, the fingers closing along the shelf's lip; lifted, carried high, turned
    about the lip's direction until it lies parallel to the shelf (tilt), brought over the spot and down
    onto the shelf along its normal (settle), let go (it slides down to the lip) and backed off.

    LIBERO's `under` for the rack's `top_region` wants the bottle's reference point (its bottom's centre)
    within 10 cm up the shelf from the lip, within 2.2 cm of the strip along the normal and 10 cm along
    the lip: a bottle standing up never is; one lying on the shelf, bottom down the slope, is."""

    side_offset = (0.04, 0.07)  # m along the lip from the region's centre (its middle holds the rack's post)
    up_offset = (0.02, 0.04)  # m up the shelf from the lip, where the bottom is let go
    standoff = (0.04, 0.06)  # m above the shelf (along its normal) where the tilted bottle is brought

    def draw(self, env, obs: dict) -> None:
        self.frame = slope_frame(env, self.place.name)
        super().draw(env, obs)
        centre, up_slope, normal, lip = self.frame
        low, high = instance_box(env, self.target)
        self.radius = 0.5 * float(min(high[:2] - low[:2]))
        side = 1.0 if np.dot(position(env, self.target) - centre, lip) >= 0 else -1.0
        self.bottom = (
            centre
            + side * float(self.rng.uniform(*self.side_offset)) * lip
            + float(self.rng.uniform(*self.up_offset)) * up_slope
            + self.radius * normal
        )
        self.lift_clearance += 0.03
        self.settle_standoff = float(self.rng.uniform(*self.standoff))

    def top_grasps(self, env, centre, high, tall, height):
        """By its top, the fingers closing along the lip: the turn onto the shelf is about that axis."""
        depth = self.top_grasp if tall else min(0.03, 0.4 * height)
        offset = np.array([0.0, 0.0, high[2] - centre[2] - depth])
        lip = self.frame[3]
        return [(offset, float(np.arctan2(lip[1], lip[0])))]

    def grip_rotation(self) -> np.ndarray:
        """Lying along the shelf from the tilt on, through the let-go."""
        if self.phase in ("tilt", "settle", "release", "retreat"):
            return self.tilted()[0]
        return top_down(self.yaw)

    def tilted(self) -> tuple[np.ndarray, float]:
        """(the grip's rotation lying on the shelf, the angle turned from upright)."""
        up_slope = self.frame[1]
        axis = np.cross([0.0, 0.0, 1.0], up_slope)
        angle = float(np.arccos(np.clip(up_slope[2], -1.0, 1.0)))
        return axis_rotation(axis, angle) @ top_down(self.yaw), angle

    def step(self, env, obs: dict) -> np.ndarray:
        if self.phase not in ("over", "tilt", "settle"):
            return super().step(env, obs)
        eef = obs["robot0_eef_pos"]
        _, up_slope, normal, _ = self.frame
        lying, _ = self.tilted()
        obj = position(env, self.target)
        if self.phase == "over":  # the phase after the lift: turn the bottle while carrying it high
            self.reach = float(eef[2] - obj[2])  # grip site to bottom, along the object's axis
            self.begin("tilt")
        grip = self.bottom + self.reach * up_slope
        rot = rotate_towards(env, lying, self.speed)
        if grasp_point_drift(env, self.target, eef, self.hold_local) > self.slip_tolerance:
            return self.start_over(env, obs, eef, rot)
        if self.phase == "tilt":
            above = grip + self.settle_standoff * normal
            high = np.append(above[:2], max(above[2], self.carry_z))
            turned = rotation_error(env, lying) < 0.15
            target = above if turned and within(eef[:2], above[:2], 0.03) else high
            arrived = turned and within(eef, above, 0.015)
            return self.go(eef, target, CLOSE, rot, until=arrived or self.steps_in_phase > 80, then="settle")
        # settle: along the normal onto the shelf; let go once there or once it stops going down
        target = grip - 0.005 * normal
        stuck = self.steps_in_phase > 6 and np.dot(eef - grip, normal) < 0.01
        arrived = within(eef, grip, 0.008) or stuck or self.steps_in_phase > 40
        return self.go(eef, target, CLOSE, rot, until=arrived, then="release")

    def let_go(self, eef: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Open in place, then back off along the shelf's normal and up."""
        if self.phase == "release":
            if self.steps_in_phase == 1:
                self.release_at = eef.copy()
            return self.hold(eef, OPEN, rot, self.release_steps, then="retreat")
        away = self.release_at + self.retreat_height * (self.frame[2] + np.array([0.0, 0.0, 1.0]))
        if within(eef, away, 0.02):
            return self.finish(eef, rot)
        return self.move_towards(eef, away, OPEN, rot)


class MoveDrawer(Skill):
    """turn (to a point before the handle, the grip tilted towards it) -> reach (fingers round the
    handle) -> close -> slide (until the drawer is `open_to` out) -> release -> back (away from the
    handle) -> upright (up, fingers pointing down again).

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

    def __init__(self, rng, noise, region: str, open_to: float) -> None:
        super().__init__(rng, noise)
        self.region, self.open_to = region, open_to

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


__all__ = [
    "FreeSpot",
    "InRegion",
    "LayOnSlope",
    "MoveDrawer",
    "OnObject",
    "PickPlace",
    "Place",
    "Push",
    "Skill",
    "TurnKnob",
    "can_grasp",
    "geom_boxes",
    "hand_hits",
    "height_under",
    "instance_box",
    "nearest_yaw",
    "opened_drawer_boxes",
    "overhangs",
    "owner",
    "place_for",
    "pointing",
    "position",
    "scene_boxes",
    "slope_frame",
    "swept_height",
]
