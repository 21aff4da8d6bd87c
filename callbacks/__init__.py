"""Lightning callbacks of vla (an importable package, referenced from configs/callbacks)."""

from callbacks.rollout_eval import RolloutEvalCallback
from callbacks.weak_checkpoint import WeakCheckpoint

__all__ = ["RolloutEvalCallback", "WeakCheckpoint"]
