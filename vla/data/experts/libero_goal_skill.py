"""The LIBERO-Goal skills' shared base (`Skill`): the pieces a task expert plans with, one after another.

Each skill is a small phased expert (`PhasedExpert`) that ends: `finished` turns true once its last phase
is done, and the task expert then starts the next one. Skills are parameterised by the BDDL's instance and
region names and read everything from the simulator: poses, the collision geometry (`scene_boxes`), the
fixtures' joints and the regions' sites. None of them reads an official init state or the task's name.

The skills (`libero_goal_pick`, `libero_goal_slope`, `libero_goal_fixtures`, `libero_goal_push`):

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
from vla.data.experts.geometry import within
from vla.data.experts.libero_goal_paths import swept_height
from vla.data.experts.libero_goal_scene import scene_boxes
from vla.data.experts.phases import PhasedExpert

HAND_REACH = 0.11  # m: the hand's half-width along the fingers' closing axis, what a transit sweeps
TRANSIT_CLEARANCE = 0.03  # m the grip site passes above everything under the hand (fingertips: 2 cm)
PRE_CLOSE = 0.02  # m from the grasp where the fingers start closing (they take ~11 steps to shut)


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
