# @package _global_
# The candidates for ours' tuned arm (relative_pilot, issue #14), run on pilot states only, beside
# `relative` itself (tau = 1, execute = medoid; list both groups in the part): the threshold tau in nats
# (on demonstration states the translation uncertainty, magnitude removed, rises 0.17 nats per step on
# Lift, 0.10 on Stack, 0.05 on PickPlaceCan and 0.16-0.24 near contact on all four: docs/entropy) and the consensus
# (medoid) against sample 0. vla.protocol.pilot_choices gives relative_pilot the best one's tau / execute.
strategies:
  relative_tune_t0p5:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 0.5
    execute: medoid
  relative_tune_t2:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 2.0
    execute: medoid
  relative_tune_t3:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 3.0
    execute: medoid
  relative_tune_t1_first:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 1.0
    execute: first
