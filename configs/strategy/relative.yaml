# @package _global_
# Ours (issue #14, vla.inference.relative): execute until the samples' spread relative to the planned motion
# has risen by tau nats, then replan; execute the medoid sample. tau is tuned on pilot states only.
strategies:
  relative:
    _target_: vla.inference.strategies.RelativeChunking
    num_samples: 20
    tau: 1.0
    min_chunk: 2
    execute: medoid
    delay: 0
