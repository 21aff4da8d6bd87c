# @package _global_
# Replan after 4 actions: more closed-loop, 4x the inference calls.
strategies:
  fixed_h4:
    _target_: vla.inference.strategies.FixedChunk
    h: 4
