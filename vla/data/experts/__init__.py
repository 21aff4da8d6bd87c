"""Scripted experts: one per task, registered by task name."""

from vla.data.experts import (
    door,  # noqa: F401
    libero,  # noqa: F401
    libero_goal,  # noqa: F401
    libero_long,  # noqa: F401
    lift,  # noqa: F401  (registers)
    nut_assembly,  # noqa: F401
    pick_place,  # noqa: F401
    stack,  # noqa: F401
)
from vla.data.experts.base import EXPERTS, ExpertNoise, ScriptedExpert, make_expert, register_expert

__all__ = ["EXPERTS", "ExpertNoise", "ScriptedExpert", "make_expert", "register_expert"]
