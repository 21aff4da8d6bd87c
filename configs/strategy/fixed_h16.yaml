# @package _global_
# Fixed h = 16 alone, named as in fixed_main: the pilot's checkpoint sweep measures each checkpoint's base
# success with it (vla.protocol.select_checkpoints).
strategies:
  fixed_h16:
    _target_: vla.inference.strategies.FixedChunk
    h: 16
