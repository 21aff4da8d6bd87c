"""The LIBERO-10 scene read from the simulator: BDDL places and their owners, the colliding geoms of
objects and fixtures (world-axis and oriented boxes), the surface under a point (a ray cast), and the
drawers' slide joints."""

from __future__ import annotations

import re

import mujoco
import numpy as np

from vla.data.experts.libero import body_geoms, owner, world_box
from vla.data.experts.libero_long_geometry import Solids, angle_of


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


def solid_geoms(sim, body: int) -> list[int]:
    """The geoms of one body that anything collides with (the microwave's collide by affinity alone)."""
    model = sim.model
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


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
