"""The LIBERO-10 skills' geometry that needs no simulator: the Panda hand as points about the grip
site, oriented collision boxes (`Solids`) and how much of the hand meets them, pitched grip rotations,
angles, and the highest box along a way."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the Panda hand about the grip site (its collision meshes): half its length along the closing axis and half
# its thickness across, its lowest point above the site, and how far the fingertips reach below the site
HAND_HALF = (0.104, 0.032)
HAND_LIFT = 0.031
FINGER_DROP = 0.009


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


def hand_front(pitch: float) -> float:
    """How far ahead of the grip site (m, along the pitch's horizontal direction) the hand reaches; negative:
    behind it. The hand's lowest edge leads; the fingers are ahead of it once pitched enough."""
    half_across, lift = HAND_HALF[1], HAND_LIFT
    return half_across * np.cos(pitch) - lift * abs(np.sin(pitch))
