"""The phase stepping the scripted experts share, written once.

Each expert is a small state machine: a named phase, the steps spent in it, and per phase a target
and an exit test. The moves here are the kinds of phase there are (move until a test holds, hold
still while the fingers close or open, rise, approach or give up and plan afresh), plus the grasp
(hover -> descend -> close) and the let-go (release -> retreat) that the pick-and-place experts run.
Every move draws the same action noise, once per step, so an expert's random draws stay in order.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from vla.data.experts.base import CLOSE, OPEN, ScriptedExpert
from vla.data.experts.geometry import within

GRASP_PHASES = ("hover", "descend", "close")
RETREAT = np.array([0.0, 0.0, 0.05])  # straight up: the gripper backs off what it let go or missed


class PhasedExpert(ScriptedExpert):
    """An expert as a sequence of named phases; subclasses start one in `plan` and write `step`.

    `steps_in_phase` counts the current phase's steps, this one included, so holds and timeouts read
    it instead of each phase keeping a counter. The grasp reads the per-episode draws named below.
    """

    phase = ""
    steps_in_phase = 0
    # the grasp's draws, set by `plan`
    hover_height: float  # m above the object (or the grasp point) before descending
    hover_offset: np.ndarray  # horizontal miss of the hover point
    close_steps: int  # how long the fingers take to close
    release_steps: int  # and to open
    # the grasp's tolerances, per expert
    hover_tolerance = 0.02  # m: near enough the hover point to descend
    grasp_tolerance = 0.01  # m: near enough the grasp point to close
    descend_timeout: int | None = 40  # steps before a blocked descent plans afresh; None: never

    def begin(self, phase: str) -> None:
        self.phase, self.steps_in_phase = phase, 0

    def act(self, env, obs: dict) -> np.ndarray:
        self.steps_in_phase += 1
        return self.step(env, obs)

    @abstractmethod
    def step(self, env, obs: dict) -> np.ndarray:
        """This step's action, from the current phase."""

    # the kinds of phase ------------------------------------------------------------------
    def go(
        self,
        eef: np.ndarray,
        target: np.ndarray,
        gripper: float,
        rot: np.ndarray | None,
        *,
        until: bool,
        then: str,
    ) -> np.ndarray:
        """Move towards `target`; once `until` holds, the next step is phase `then`'s."""
        if until:
            self.begin(then)
        return self.move_towards(eef, target, gripper, rot)

    def hold(
        self, eef: np.ndarray, gripper: float, rot: np.ndarray | None, steps: int, then: str
    ) -> np.ndarray:
        """Stay put for `steps` steps with the gripper commanded: fingers take a while to close or open."""
        return self.go(eef, eef, gripper, rot, until=self.steps_in_phase >= steps, then=then)

    def rise(
        self,
        eef: np.ndarray,
        z: float,
        rot: np.ndarray | None,
        *,
        margin: float = 0.0,
        then: str | None = None,
    ) -> np.ndarray:
        """Straight up to height `z`, holding on; phase `then` once within `margin` below it (None: stay)."""
        target = np.array([eef[0], eef[1], z])
        if then is not None and eef[2] > z - margin:
            self.begin(then)
        return self.move_towards(eef, target, CLOSE, rot)

    def reach_or_retry(
        self,
        env,
        obs: dict,
        eef: np.ndarray,
        target: np.ndarray,
        rot: np.ndarray | None,
        *,
        arrived: bool,
        then: str,
        timeout: int | None,
    ) -> np.ndarray:
        """Open-handed towards `target`; still short after `timeout` steps, a finger is caught: plan afresh."""
        if arrived:
            self.begin(then)
        elif timeout is not None and self.steps_in_phase > timeout:
            self.plan(env, obs)
        return self.move_towards(eef, target, OPEN, rot)

    def retreat(self, eef: np.ndarray, rot: np.ndarray | None) -> np.ndarray:
        return self.move_towards(eef, eef + RETREAT, OPEN, rot)

    def start_over(self, env, obs: dict, eef: np.ndarray, rot: np.ndarray | None) -> np.ndarray:
        """The object got away (missed, slipped, fell): plan afresh from where it lies, backing off meanwhile."""
        self.plan(env, obs)
        return self.retreat(eef, rot)

    # the grasp and the let-go of the pick-and-place experts ------------------------------
    def grasp_step(
        self,
        env,
        obs: dict,
        eef: np.ndarray,
        hover_over: np.ndarray,
        grasp: np.ndarray,
        rot: np.ndarray | None,
    ) -> np.ndarray:
        """hover (above `hover_over`, wrist ready) -> descend (to `grasp`) -> close -> phase "lift"."""
        if self.phase == "hover":
            hover = hover_over + self.hover_offset + np.array([0.0, 0.0, self.hover_height])
            ready = within(eef, hover, self.hover_tolerance) and self.wrist_ready(env)
            return self.go(eef, hover, OPEN, rot, until=ready, then="descend")
        if self.phase == "descend":
            arrived = self.grasp_reached(obs, eef, grasp)
            return self.reach_or_retry(
                env, obs, eef, grasp, rot, arrived=arrived, then="close", timeout=self.descend_timeout
            )
        action = self.hold(eef, CLOSE, rot, self.close_steps, then="lift")
        if self.phase == "lift":
            self.grasped()
        return action

    def release_step(self, eef: np.ndarray, rot: np.ndarray | None) -> np.ndarray:
        """release (open in place for `release_steps`) -> retreat (up, for good)."""
        if self.phase == "release":
            return self.hold(eef, OPEN, rot, self.release_steps, then="retreat")
        return self.retreat(eef, rot)

    # hooks for the grasp ------------------------------------------------------------------
    def wrist_ready(self, env) -> bool:
        """Whether the wrist is turned for the grasp; the descent waits for it."""
        return True

    def grasp_reached(self, obs: dict, eef: np.ndarray, grasp: np.ndarray) -> bool:
        """Whether the fingers surround the grasp point, so closing them grips the object."""
        return within(eef, grasp, self.grasp_tolerance)

    def grasped(self) -> None:
        """Called once, when the fingers have closed: a place to change the plan for the carry."""
