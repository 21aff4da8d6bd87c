defaults:
  - rollout_eval
  - model_checkpoint
  - weak_checkpoint
  - progress
  - _self_
