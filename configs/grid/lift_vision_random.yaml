# @package _global_
# grid=lift_vision with the vision tower's weights random instead of ImageNet's (issue #15: pretrained vs
# random), everything else equal: the same training recipe and seed, the same 100 initial states, so that
# scripts/compare_runs.py pairs them state by state. One strategy, h = 16 (the training rollouts' and the
# comparison's): the question is the tower, not the chunking, and 2 cores evaluate one arm in ~10 min.
defaults:
  - lift_vision
  - _self_
grid_name: lift_vision_random
train_overrides: [callbacks.rollout_eval=null, model.policy.encoder.pretrained=false]
parts:
  main:
    strategies: [fixed_h16]
