"""The design card's top-level `callbacks/`: a re-export of `vla.callbacks`, where the callbacks live.
Nothing in `vla/` imports this package, and it is not installed: it serves code run from the repo root."""

from vla.callbacks import RolloutEvalCallback, WeakCheckpoint

__all__ = ["RolloutEvalCallback", "WeakCheckpoint"]
