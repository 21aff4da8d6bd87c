# @package _global_
# Fixed h = 2 alone, named as in fixed_main: a main part runs the pilot's best fixed h by itself
# (grid=libero: one suite's best h, not all four).
strategies:
  fixed_h2:
    _target_: vla.inference.strategies.FixedChunk
    h: 2
