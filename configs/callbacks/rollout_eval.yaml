rollout_eval:
  _target_: vla.callbacks.RolloutEvalCallback
  env: ${env}
  strategies: ${strategies}
  tasks: null             # several tasks: a list (default: env.task)
  num_episodes: 20
  every_n_epochs: 30
  num_envs: 4             # envs stepped as one batch
  subprocess: false       # true: one spawned worker process per env
  torch_threads: 1        # inference threads during rollouts (more only wait on a busy CPU)
  horizon: null           # rollout cap; null = the task's
  seed: ${seed}
  reference: null         # paired comparisons (McNemar) against this strategy; null = the first
  checkpoint_strategy: null   # keep checkpoints/best_success.ckpt on its best success; null = reference
  artifacts: true
  progress: true          # a progress bar per strategy
  video_episodes: 2       # mp4 of the first episodes of each strategy (rollouts/epoch_NNN/videos/)
  video_camera: agentview
  perturbation: null      # e.g. {displace_prob: 1.0, displace_distance: [0.03, 0.06]} or {init_range_scale: 2.0}
  on_last_epoch: true
  output_dir: ${paths.output_dir}
