"""Laying a tall object (the wine bottle) on an inclined shelf (the rack's): the shelf's frame as
LIBERO's `under` measures it, and the pick-and-place that turns the bottle onto it (`LayOnSlope`)."""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, OPEN
from vla.data.experts.geometry import rotate_towards, top_down, within
from vla.data.experts.libero import owner
from vla.data.experts.libero_goal_hand import rotation_error
from vla.data.experts.libero_goal_pick import PickPlace
from vla.data.experts.libero_goal_scene import (
    grasp_point_drift,
    instance_box,
    instance_geoms,
    position,
    site_frame,
)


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
