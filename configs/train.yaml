# The main job: collect Lift demos (if missing), train the policy, compare strategies in rollouts.
defaults:
  - _self_
  - paths: default
  - env: lift_lowdim
  - data: demos
  - model: flow_mlp
  - strategy: [fixed, fixed_short, ema, bid, aac]
  - callbacks: default
  - logger: [csv, wandb]
  - trainer: default
  - hydra: default
  - experiment: null
  - debug: null

task_name: train
seed: 0
allow_remote_code: false   # true lets a model folder's own Python run (transformers trust_remote_code): only on the command line, never from a file
ckpt_path: null          # a checkpoint to resume from (optimizer, schedule and epoch restored)
optimized_metric: val/loss
strategies: {}           # filled by the strategy group: name -> RolloutStrategy
weak_checkpoint: ${paths.output_dir}/checkpoints/weak.ckpt   # BID's weak policy (callbacks/weak_checkpoint)
