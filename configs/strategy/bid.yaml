# @package _global_
# Bidirectional decoding (Liu et al. 2025), official defaults: N = 15, num_mode = 3, beta = 0.5, h = 8.
# Without a weak checkpoint it runs without forward contrast (records say forward_contrast: false).
strategies:
  bid:
    _target_: vla.inference.strategies.BidirectionalDecoding
    h: 8
    num_samples: 15
    num_mode: 3
    beta: 0.5
    weak_checkpoint: ${weak_checkpoint}   # used once it exists
    delay: 0
