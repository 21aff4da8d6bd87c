"""The LIBERO-Goal scene read from the simulator: BDDL instances, their poses and collision boxes
(world-axis, one per geom), region sites, drawer joints. The skills plan from these alone, never from an
official init state or the task's name."""

from __future__ import annotations

import numpy as np

from vla.data.experts.libero import body_geoms, world_box

ROBOT_PREFIXES = ("robot", "gripper", "mount")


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
