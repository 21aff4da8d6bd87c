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

Here: the task expert (`LongExpert`), the goal's skills (`skills_for`) and the registration of libero_10-*;
the skills are in `libero_long_pick`, `libero_long_fixtures` and `libero_long_microwave`, what they plan
with in `libero_long_geometry`, `libero_long_scene` and `libero_long_wrist`.
"""

from __future__ import annotations

import numpy as np

from vla.data.experts.base import OPEN, ExpertNoise, ScriptedExpert, register_expert
from vla.data.experts.libero_long_fixtures import PushDrawer, TurnKnob
from vla.data.experts.libero_long_microwave import SwingDoor, microwave_skills
from vla.data.experts.libero_long_pick import PickPlace
from vla.data.experts.libero_long_scene import category, drawer_joint, place_owner
from vla.data.experts.libero_long_skill import Move, Skill
from vla.envs.libero import task_goal
from vla.envs.libero_bddl import Predicate
from vla.envs.libero_tasks import LIBERO_TASKS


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


def close_skill(rng, noise, env, place: str) -> Skill:
    """What shuts `place`: a drawer region is pushed in; the microwave's door is swung to."""
    if drawer_joint(env, place) is not None:
        return PushDrawer(rng, noise, place)
    return SwingDoor(rng, noise, place)


def _register(name: str) -> None:
    @register_expert(name)
    class _Expert(LongExpert):
        task = name

    _Expert.__name__ = _Expert.__qualname__ = f"LiberoLongExpert_{name.replace('-', '_')}"


for _name, _task in LIBERO_TASKS.items():
    if _task.suite == "libero_10":
        _register(_name)
