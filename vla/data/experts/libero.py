"""LIBERO-Spatial and LIBERO-Object: pick one object up and put it on the plate or into the basket.

One phased expert for both suites, steering by the poses in the observations and the objects' collision
boxes in the simulator (never an official init state: demonstrations start from sampled placements).

- Spatial: the black bowl is grasped by its rim, the fingers closing across the wall at a point of the
  rim facing the robot (a random angle about that), carried high (it may start in a drawer, on the
  cabinet or on the stove) and lowered centred over the plate: LIBERO's `On` needs the bowl within 3 cm
  of the plate's centre, touching it.
- Object: the grocery item is grasped from above across its narrow side, near its top, lifted over the
  basket's rim and let go over the basket's centre, inside its `contain` region.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import CLOSE, register_expert
from vla.data.experts.geometry import gripper_yaw, nearest_yaw, rotate_towards, top_down, within, yaw_error
from vla.data.experts.phases import GRASP_PHASES, PhasedExpert
from vla.envs.libero import task_goal
from vla.envs.libero_tasks import LIBERO_TASKS


def owner(place: str, instances) -> str:
    """The instance a BDDL place belongs to: itself, or the one whose region it is (basket_1_contain_region)."""
    names = sorted((n for n in instances if place == n or place.startswith(f"{n}_")), key=len)
    if not names:
        raise ValueError(f"no instance owns the place {place!r} (instances: {sorted(instances)})")
    return names[-1]


def body_geoms(sim, root_body: str) -> list[int]:
    """Collision geoms of a body and of every body below it."""
    model = sim.model
    root = model.body_name2id(root_body)
    bodies = {root}
    for b in range(model.nbody):  # parents come before children in MuJoCo's body order
        if model.body_parentid[b] in bodies:
            bodies.add(b)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and model.geom_contype[g]]


def world_box(sim, geoms: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The world-axis bounding box (low, high corners) of the geoms' own boxes."""
    lows, highs = [], []
    for g in geoms:
        centre, half = sim.model.geom_aabb[g][:3], sim.model.geom_aabb[g][3:]
        rot = sim.data.geom_xmat[g].reshape(3, 3)
        middle = sim.data.geom_xpos[g] + rot @ centre
        reach = np.abs(rot) @ half
        lows.append(middle - reach)
        highs.append(middle + reach)
    return np.min(lows, axis=0), np.max(highs, axis=0)


def narrow_yaw(sim, geoms: list[int]) -> float | None:
    """The world yaw of the object's narrow horizontal side (None: round, any yaw grips it)."""
    g = max(geoms, key=lambda i: float(np.prod(sim.model.geom_aabb[i][3:])))
    rot, half = sim.data.geom_xmat[g].reshape(3, 3), sim.model.geom_aabb[g][3:]
    horizontal = [i for i in range(3) if abs(rot[2, i]) < 0.7]  # local axes lying flat
    if len(horizontal) < 2:
        return None
    a, b = sorted(horizontal, key=lambda i: half[i])[:2]
    if half[b] - half[a] < 0.004:
        return None
    return float(np.arctan2(rot[1, a], rot[0, a]))


def wrist_safe_yaw(env, current: float, target: float) -> float:
    """The grip yaw equal to `target` modulo pi that keeps the wrist farthest from its stops: a top-down
    grasp turns the last joint by about minus the yaw change (more, with the arm's other joints), so of
    the two half-turn twins the nearer one can run it into its limit."""
    wrist = float(env.robots[0]._joint_positions[-1])
    nearest = nearest_yaw(current, target, np.pi)
    twins = [nearest + k * np.pi for k in (-1, 0, 1)]  # the rotation input takes the shorter way round
    return min(
        (y for y in twins if abs(y - current) < np.pi - 0.05), key=lambda y: abs(wrist - (y - current))
    )


class LiberoPickPlaceExpert(PhasedExpert):
    """hover -> descend -> close -> lift -> over (the goal) -> lower -> release -> retreat."""

    hover_tolerance = 0.02
    descend_timeout = 40
    # LIBERO's caps (220 / 280 steps) hold the authors' human demos with little room: brisk moves
    speed_range = (0.85, 1.0)
    position_gain = 2.0
    carry_height = 0.15  # m above the higher of the goal's top and where the object started
    rim_inset = 0.012  # bowl: how far inside the rim's outer edge the fingers close

    def plan(self, env, obs: dict) -> None:
        task = LIBERO_TASKS[self.task]
        (move,) = task_goal(self.task)  # (On bowl plate) or (In item basket_1_contain_region)
        self.target, self.goal = move.args[0], owner(move.args[1], env.objects_dict)
        self.is_bowl = task.suite == "libero_spatial"
        sim = env.sim
        self.target_geoms = body_geoms(sim, env.objects_dict[self.target].root_body)
        self.goal_geoms = body_geoms(sim, env.objects_dict[self.goal].root_body)
        low, high = world_box(sim, self.target_geoms)
        centre = obs[f"{self.target}_pos"]
        self.start_top = float(high[2])  # lift clear of what it stood on or in (a drawer, the stove)
        self.begin("hover")
        self.speed = float(self.rng.uniform(*self.speed_range))
        self.hover_height = float(self.rng.uniform(0.04, 0.09))
        self.hover_offset = self.jitter() * np.array([1.0, 1.0, 0.0])
        self.close_steps = 8 + min(self.pause(), 3)
        self.release_steps = 6 + min(self.pause(), 3)
        self.clearance = float(self.rng.uniform(0.0, 0.06))
        current = gripper_yaw(env)
        if self.is_bowl:
            radius = 0.5 * float(min(high[0] - low[0], high[1] - low[1]))
            base = np.asarray(env.robots[0].base_pos[:2])
            towards_robot = np.arctan2(*(base - centre[:2])[::-1])
            angle = towards_robot + float(self.rng.uniform(-0.6, 0.6))
            offset = (radius - self.rim_inset) * np.array([np.cos(angle), np.sin(angle)])
            self.grasp_offset = np.append(offset, high[2] - centre[2] - 0.02)
            self.yaw = wrist_safe_yaw(env, current, angle)  # fingers close across the wall
        else:
            height = float(high[2] - low[2])
            self.grasp_offset = np.array([0.0, 0.0, high[2] - centre[2] - min(0.03, 0.4 * height)])
            narrow = narrow_yaw(sim, self.target_geoms)
            spread = float(self.rng.uniform(-0.25, 0.25))
            self.yaw = wrist_safe_yaw(env, current, current + spread if narrow is None else narrow + spread)
        self.drop_jitter = self.rng.normal(0.0, 0.004 if self.is_bowl else 0.01, 2)

    def wrist_ready(self, env) -> bool:
        return yaw_error(env, self.yaw) < 0.1

    def grasp_reached(self, obs: dict, eef: np.ndarray, grasp: np.ndarray) -> bool:
        """A fingertip resting on the rim or the item stops the descent short: close if the fingers are
        around the grasp point all the same."""
        low_enough = self.steps_in_phase > 12 and eef[2] < grasp[2] + 0.02
        return within(eef, grasp, 0.01) or (low_enough and np.linalg.norm((grasp - eef)[:2]) < 0.012)

    def step(self, env, obs: dict) -> np.ndarray:
        eef, obj = obs["robot0_eef_pos"], obs[f"{self.target}_pos"]
        rot = rotate_towards(env, top_down(self.yaw), self.speed)
        if self.phase in GRASP_PHASES:
            grasp = obj + self.grasp_offset
            return self.grasp_step(env, obs, eef, grasp, grasp, rot)
        hold = eef - obj
        _, goal_high = world_box(env.sim, self.goal_geoms)
        goal_centre = obs[f"{self.goal}_pos"][:2] + self.drop_jitter
        carry_z = max(goal_high[2], self.start_top) + self.carry_height + self.clearance
        slipped = np.linalg.norm(hold - self.grasp_offset) > 0.05
        if self.phase in ("lift", "over", "lower") and slipped:
            return self.start_over(env, obs, eef, rot)  # it slipped out of the fingers
        if self.phase == "lift":
            return self.rise(eef, max(carry_z, eef[2]), rot, margin=0.03, then="over")
        over = np.append(goal_centre + hold[:2], carry_z)
        if self.phase == "over":
            there = within(eef[:2], over[:2], 0.012) or (self.steps_in_phase > 40 and within(eef, over, 0.03))
            return self.go(eef, over, CLOSE, rot, until=there, then="lower")
        if self.phase == "lower":
            low, _ = world_box(env.sim, self.target_geoms)
            rest = goal_high[2] + (0.005 if self.is_bowl else 0.03)
            target = np.append(over[:2], eef[2] - (low[2] - rest))
            arrived = low[2] < rest + 0.01 or self.steps_in_phase > 60
            return self.go(eef, target, CLOSE, rot, until=arrived, then="release")
        return self.release_step(eef, rot)


def _register(name: str) -> None:
    @register_expert(name)
    class _Expert(LiberoPickPlaceExpert):
        task = name

    _Expert.__name__ = _Expert.__qualname__ = f"LiberoExpert_{name.replace('-', '_')}"


for _name, _task in LIBERO_TASKS.items():
    if _task.suite in ("libero_spatial", "libero_object"):
        _register(_name)
