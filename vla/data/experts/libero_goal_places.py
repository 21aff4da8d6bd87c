"""Where a LIBERO-Goal skill puts an object: on another object, inside a region's site, or a free spot
of the table out of the way of what will be there later. Each place draws its spot once per attempt."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from vla.data.experts.geometry import top_down
from vla.data.experts.libero_goal_hand import hand_hits
from vla.data.experts.libero_goal_paths import clear_of, height_under
from vla.data.experts.libero_goal_scene import (
    instance,
    instance_box,
    position,
    region_half_extent,
    scene_boxes,
    site_frame,
)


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
    after what it stands on. With `towards` (an xy the hand works at next, such as the drawer's), of all
    such spots within 20 cm the one with the shortest way from the object there and on to `towards`."""

    def __init__(self, avoid, name: str = "main_table", towards: np.ndarray | None = None) -> None:
        super().__init__(name)
        self.avoid, self.towards = avoid, towards
        self.angles = 24 if towards is None else 72  # the ways round tried at each distance

    def draw(self, env, rng: np.random.Generator, footprint: float, moved: str) -> None:
        start = position(env, moved)
        low, high = instance_box(env, moved)
        boxes = scene_boxes(env, exclude=(moved,))
        base = np.asarray(env.robots[0].base_pos)
        grip = np.array([0.0, 0.0, high[2] - start[2] - 0.02])
        best, shortest = start[:2], np.inf  # nowhere better: leave it be
        for radius in np.arange(0.05, 0.2, 0.01):
            angles = rng.uniform(0.0, 2 * np.pi) + np.linspace(0.0, 2 * np.pi, self.angles, endpoint=False)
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
                if any(hand_hits(self.avoid, eef + up, top_down(towards)) for up in lifts):
                    continue
                if self.towards is None:  # the nearest
                    self.spot = spot
                    return
                way = radius + float(np.linalg.norm(np.asarray(self.towards)[:2] - spot))
                if way < shortest:
                    best, shortest = spot, way
        self.spot = best

    def point(self, env) -> np.ndarray:
        return self.spot


def place_for(env, name: str, **kwargs) -> Place:
    """The place a BDDL goal names: a region site, or an object."""
    if name in env.object_sites_dict:
        return InRegion(name, **kwargs)
    instance(env, name)  # a clear error for an unknown name
    return OnObject(name)
