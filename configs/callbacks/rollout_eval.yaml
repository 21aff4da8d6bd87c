rollout_eval:
  _target_: callbacks.rollout_eval.RolloutEvalCallback
  env: ${env}
  strategies: ${strategies}
  num_episodes: 20
  every_n_epochs: 30
  num_envs: 4             # envs stepped as one batch in this process
  horizon: null          # rollout cap; null = the task's
  seed: ${seed}
  on_last_epoch: true
  output_dir: ${paths.output_dir}
