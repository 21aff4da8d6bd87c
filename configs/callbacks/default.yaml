defaults:
  - rollout_eval
  - model_checkpoint
  - progress
  - _self_
