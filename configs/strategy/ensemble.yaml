# @package _global_
# ACT temporal ensembling: query every step, average all chunks covering it (w_i = exp(-coeff * i)).
strategies:
  ensemble:
    _target_: vla.inference.strategies.TemporalEnsembling
    coeff: 0.01
    delay: 0
