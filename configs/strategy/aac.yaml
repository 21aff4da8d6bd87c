# @package _global_
# Adaptive action chunking (the paper): N = 20 samples, alpha = 3, the authors' defaults.
strategies:
  aac:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 3.0            # or auto: the demos' motion at its 90th percentile, stored in the checkpoint
    gripper_weight: 0.2
    min_chunk: 2
    execute: first        # first | mean | bid
    delay: 0
