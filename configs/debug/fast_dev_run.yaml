# @package _global_
# One batch of training and validation, one short rollout per strategy: a smoke test of the whole job.
trainer:
  fast_dev_run: true
data:
  num_demos: 3
  collect:
    workers: 1
callbacks:
  rollout_eval:
    num_episodes: 1
    num_envs: 1
    max_steps: 20
    video_episodes: 0
    progress: false
