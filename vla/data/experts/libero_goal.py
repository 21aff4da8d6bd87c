"""LIBERO-Goal: ten goals in one kitchen scene (a cabinet with three drawers, a flat stove, a plate, a black
bowl, a wine bottle and rack, cream cheese), each expert planned from its task's BDDL goal.

Every conjunct of the goal becomes skills (the `vla.data.experts.libero_goal_*` modules), run in turn:

- `(Open <drawer region>)`: pull that drawer out by its handle; `(Close ...)` push it in.
- `(Turnon <stove>)`: push the knob's grip round until the stove is on; `(Turnoff ...)` back.
- `(On|In <object> <place>)`: pick the object up and put it on the object or in the region named (on an
  inclined region, the wine rack's shelf, a bottle is laid down along it, `LayOnSlope`); a flat
  object wider than the fingers open (the plate), going to a region of the surface it stands on, is
  pushed there instead; a drawer's region that is shut is opened first, and where the opened drawer
  would hang over the object so that no grasp from above reaches it (the bowl of task 3: the top
  drawer's front covers half of it 10 cm up, and the hand stands 12 cm above its grip site), the object
  is first set down out of the drawer's way (`FreeSpot`).

A conjunct that already holds is skipped; once every skill has run and the goal still fails (the bowl
rolled off, the grasp never held), the expert plans again from what the simulator shows, at most
`max_plans` times. Demonstrations start from sampled placements only (seeds >= 0), never an official
init state.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import OPEN, ScriptedExpert, register_expert
from vla.data.experts.libero import owner
from vla.data.experts.libero_goal_fixtures import MoveDrawer, TurnKnob
from vla.data.experts.libero_goal_pick import GRIPPER_OPENING, PickPlace, can_grasp
from vla.data.experts.libero_goal_places import FreeSpot, place_for
from vla.data.experts.libero_goal_push import Push
from vla.data.experts.libero_goal_scene import (
    instance,
    instance_box,
    opened_drawer_boxes,
    overhangs,
    site_frame,
)
from vla.data.experts.libero_goal_skill import Skill
from vla.data.experts.libero_goal_slope import LayOnSlope
from vla.envs.libero import task_goal
from vla.envs.libero_bddl import Predicate
from vla.envs.libero_tasks import LIBERO_TASKS

OPEN_MARGIN = 0.008  # m beyond LIBERO's `Open` threshold a drawer is pulled (its slide ends 2 cm further)
TURN_MARGIN = 0.0  # rad beyond the `Turnon` threshold (TurnKnob adds its own random overshoot)
SET_ASIDE_LIFT = (0.008, 0.02)  # m the bottom of an object set out of a drawer's way clears the table by


def articulation(env, fixture: str) -> dict:
    return instance(env, fixture).object_properties["articulation"]


def holds(env, predicate: Predicate) -> bool:
    """Whether one conjunct of the goal holds now, by LIBERO's own predicate code."""
    return bool(env._eval_predicate([predicate.name, *predicate.args]))


def is_drawer(env, place: str) -> bool:
    return place in env.object_sites_dict and bool(env.object_sites_dict[place].joints)


def drawer_skill(env, rng, noise, region: str, opening: bool, upright: bool = True) -> MoveDrawer:
    """Pull the drawer past its `Open` threshold, or push it past its `Close` one; `upright=False` leaves the
    hand tilted at the end, for a next skill that turns it while it moves (a pick's transit)."""
    ranges = articulation(env, owner(region, env.fixtures_dict))
    if opening:
        to = -max(ranges["default_open_ranges"]) + OPEN_MARGIN
    else:
        to = -min(ranges["default_close_ranges"]) - 0.004
    return MoveDrawer(rng, noise, region, open_to=to, upright=upright)


def pushable(env, target: str, place: str) -> bool:
    """A flat object too wide for the fingers, going to a region at the height it stands at: slide it."""
    low, high = instance_box(env, target)
    width = float(min(high[:2] - low[:2]))
    flat = float(high[2] - low[2]) < 0.3 * width and width > GRIPPER_OPENING
    if not flat or place not in env.object_sites_dict:
        return False
    centre, _, _ = site_frame(env, place)
    return abs(float(centre[2]) - float(low[2])) < 0.02


def inclined(env, place: str) -> bool:
    """A region whose `under` height axis (its site's z) leans more than 30 degrees: a rack's shelf."""
    if place not in env.object_sites_dict:
        return False
    _, rot, _ = site_frame(env, place)
    return abs(float(rot[2, 2])) < np.cos(np.radians(30))


def skills_for(env, predicate: Predicate, rng: np.random.Generator, noise) -> list[Skill]:
    """The skills that make one conjunct of a goal hold."""
    name, args = predicate.name, predicate.args
    if name in ("open", "close"):
        return [drawer_skill(env, rng, noise, args[0], opening=name == "open")]
    if name in ("turnon", "turnoff"):
        ranges = articulation(env, args[0])
        if name == "turnon":
            to = min(ranges["default_turnon_ranges"]) + TURN_MARGIN
        else:
            to = max(ranges["default_turnoff_ranges"]) - 0.05
        return [TurnKnob(rng, noise, args[0], to=to)]
    if name in ("on", "in"):
        target, place = args
        skills: list[Skill] = []
        if is_drawer(env, place) and not holds(env, Predicate("open", (place,))):
            drawer = drawer_skill(env, rng, noise, place, opening=True, upright=False)  # a pick follows
            opened = opened_drawer_boxes(env, place, drawer.open_to)
            if overhangs(env, target, opened) or not can_grasp(env, target, opened):
                # the opened drawer would hang over it: slide it aside first, barely lifted
                # set down near the drawer: the hand goes there next, then carries the object into it
                drawer_xy = np.mean(np.concatenate(opened), axis=0)[:2]
                aside = FreeSpot(opened, towards=drawer_xy)
                skills.append(PickPlace(rng, noise, target, aside, clearance=SET_ASIDE_LIFT))
            skills.append(drawer)
        if pushable(env, target, place):  # its reference point slides to within a centimetre
            skills.append(Push(rng, noise, target, place_for(env, place, margin=0.012)))
        elif name == "on" and inclined(env, place):
            skills.append(LayOnSlope(rng, noise, target, place_for(env, place)))
        else:
            skills.append(PickPlace(rng, noise, target, place_for(env, place)))
        return skills
    raise ValueError(f"no skill makes the goal predicate ({name} {' '.join(args)}) hold")


class LiberoGoalExpert(ScriptedExpert):
    """The goal's conjuncts as skills, run in turn; planned again (at most `max_plans` times) while the goal
    fails after the last one."""

    task: str
    max_plans = 3

    def plan(self, env, obs: dict) -> None:
        self.goal = task_goal(self.task)
        self.plans = 0
        self.start_plan(env, obs)

    def start_plan(self, env, obs: dict) -> None:
        self.plans += 1
        self.skills: list[Skill] = [
            skill
            for predicate in self.goal
            if not holds(env, predicate)
            for skill in skills_for(env, predicate, self.rng, self.noise)
        ]
        self.current = 0
        if self.skills:
            self.skills[0].reset(env, obs)

    def act(self, env, obs: dict) -> np.ndarray:
        while self.skills and self.skills[self.current].finished:
            if self.current + 1 < len(self.skills):
                self.current += 1
                self.skills[self.current].reset(env, obs)
            elif self.plans < self.max_plans:
                self.start_plan(env, obs)
            else:
                break
        if not self.skills or self.skills[self.current].finished:  # nothing left to try: stay put
            return self.move_towards(obs["robot0_eef_pos"], obs["robot0_eef_pos"], OPEN)
        return self.skills[self.current].act(env, obs)


def _register(name: str) -> None:
    @register_expert(name)
    class _Expert(LiberoGoalExpert):
        task = name

    _Expert.__name__ = _Expert.__qualname__ = f"LiberoGoalExpert_{name.replace('-', '_')}"


for _name, _task in LIBERO_TASKS.items():
    if _task.suite == "libero_goal":
        _register(_name)
