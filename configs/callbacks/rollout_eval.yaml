# Rollouts during training: configs/rollout/default.yaml's fields (vla.eval.rollout_config.RolloutConfig)
# in this node, and when to run them and what to keep.
defaults:
  - /rollout@rollout_eval: default
  - _self_

rollout_eval:
  _target_: vla.callbacks.RolloutEvalCallback
  env: ${env}
  strategies: ${strategies}
  every_n_epochs: 30
  seed: ${seed}
  checkpoint_strategy: null   # keep checkpoints/best_success.ckpt on its best success; null = reference
  artifacts: true
  video_episodes: 2       # mp4 of the first episodes of each strategy (rollouts/epoch_NNN/videos/)
  on_last_epoch: true
  output_dir: ${paths.output_dir}
