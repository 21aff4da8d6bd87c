# @package _global_
# Execute all H = 16 actions of one sampled chunk before replanning (GR00T N1.5's default).
strategies:
  fixed:
    _target_: vla.inference.strategies.FixedChunk
    h: 16
