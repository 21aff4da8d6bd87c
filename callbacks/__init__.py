"""Lightning callbacks of vla (an importable package, referenced from configs/callbacks)."""

from callbacks.rollout_eval import RolloutEvalCallback

__all__ = ["RolloutEvalCallback"]
