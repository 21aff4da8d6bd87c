# @package _global_
# The secondary AAC arm of the protocol: alpha and `execute` chosen on pilot states (never on main ones),
# set for the registered run through the grid's eval_overrides, e.g.
#   eval_overrides: [strategies.aac_pilot.alpha=1.5, strategies.aac_pilot.execute=mean]
strategies:
  aac_pilot:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 3.0
    gripper_weight: 0.2
    min_chunk: 2
    execute: first
    delay: 0
