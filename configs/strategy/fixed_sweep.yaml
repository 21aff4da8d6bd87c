# @package _global_
# The fixed-chunk sweep of the paper's motivation: execute h of the 16 predicted actions, then replan.
strategies:
  fixed_h2:
    _target_: vla.inference.strategies.FixedChunk
    h: 2
  fixed_h4:
    _target_: vla.inference.strategies.FixedChunk
    h: 4
  fixed_h8:
    _target_: vla.inference.strategies.FixedChunk
    h: 8
  fixed_h12:
    _target_: vla.inference.strategies.FixedChunk
    h: 12
  fixed_h16:
    _target_: vla.inference.strategies.FixedChunk
    h: 16
