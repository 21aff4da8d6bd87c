# @package _global_
# The paper's AAC ablations: the number of samples N (strategy `aac` itself is N = 20, alpha = 3) and the
# entropy threshold alpha (including `auto`, calibrated on the training demos).
strategies:
  aac_n1:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 1
    alpha: 3.0
  aac_n5:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 5
    alpha: 3.0
  aac_n10:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 10
    alpha: 3.0
  aac_n40:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 40
    alpha: 3.0
  aac_alpha1p5:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 1.5
  aac_alpha6:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: 6.0
  aac_alpha_auto:
    _target_: vla.inference.strategies.AdaptiveChunking
    num_samples: 20
    alpha: auto
