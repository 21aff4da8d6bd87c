"""What every LIBERO-10 skill shares: the pick-and-place a goal predicate asks for (`Move`) and the
phased expert that reports when it is done (`Skill`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vla.data.experts.base import ExpertNoise
from vla.data.experts.phases import PhasedExpert


@dataclass(frozen=True)
class Move:
    """One pick-and-place of a goal: `target` into or onto `place`, set down `slot` (m, world xy) off the
    place's centre where two objects share it."""

    target: str
    place: str
    slot: tuple[float, float] = (0.0, 0.0)
    spot: tuple[float, float] | None = None  # a point of the table (world xy) instead of a BDDL place


class Skill(PhasedExpert):
    """A phased expert that ends: `finished` once it has let go and backed off."""

    speed_range = (0.8, 1.0)
    position_gain = 2.0
    finished = False

    def __init__(self, rng: np.random.Generator, noise: ExpertNoise | None = None) -> None:
        super().__init__(rng, noise)
        self.finished = False

    def finish_after_retreat(self, eef: np.ndarray, rot, steps: int) -> np.ndarray:
        """Back off straight up; done after `steps` steps of it."""
        if self.phase == "retreat" and self.steps_in_phase >= steps:
            self.finished = True
        return self.retreat(eef, rot)
