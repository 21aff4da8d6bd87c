"""The Panda hand as the LIBERO-Goal skills check it: its collision hull as oriented boxes tested
against the scene's boxes (`hand_hits`), grip rotations, and the wrist's pose relative to pointing down."""

from __future__ import annotations

import numpy as np

from vla.data.experts.geometry import eef_rotation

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


def way_down(grasp: np.ndarray, height: float = 0.3) -> list[np.ndarray]:
    """Grip-site poses every 3 cm straight above a grasp: the way in from any transit height."""
    return [grasp + np.array([0.0, 0.0, h]) for h in np.arange(0.0, height + 1e-9, 0.03)]
