"""Scripted experts: one per task, registered by task name."""

from vla.data.experts.base import EXPERTS, ExpertNoise, ScriptedExpert, make_expert, register_expert
from vla.data.experts import lift  # noqa: F401  (registers)

__all__ = ["EXPERTS", "ExpertNoise", "ScriptedExpert", "make_expert", "register_expert"]
