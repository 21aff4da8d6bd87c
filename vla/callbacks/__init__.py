"""Lightning callbacks of vla, referenced from configs/callbacks by their `vla.callbacks.*` paths."""

from vla.callbacks.rollout_eval import RolloutEvalCallback
from vla.callbacks.weak_checkpoint import WeakCheckpoint

__all__ = ["RolloutEvalCallback", "WeakCheckpoint"]
