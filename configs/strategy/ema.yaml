# @package _global_
# BID's EMA baseline: blend each new chunk with the previous chunk's remaining steps.
strategies:
  ema:
    _target_: vla.inference.strategies.EMABlend
    h: 8
    beta: 0.5
    delay: 0
