# @package _global_
# The candidates for the tuned AAC arm (aac_pilot), run on pilot states only beside `aac` itself (alpha = 3,
# execute = first): the issue's two suspects, an alpha too large for the experts' motion and a single noisy
# sample executed. vla.protocol.pilot_choices gives aac_pilot the alpha / execute of the best of them.
strategies:
  aac_tune_a1p5:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 1.5
    execute: first
  aac_tune_a1p5_mean:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 1.5
    execute: mean
  aac_tune_a3_mean:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 3.0
    execute: mean
  aac_tune_a6:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 6.0
    execute: first
