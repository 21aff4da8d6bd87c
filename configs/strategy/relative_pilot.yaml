# @package _global_
# Ours (issue #14) with tau and `execute` chosen on pilot states (vla.protocol.pilot_choices from the
# relative_tune candidates), set for a registered run through the grid's `choices.strategy_params`.
strategies:
  relative_pilot:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 1.0
    min_chunk: 2
    execute: medoid
    delay: 0
