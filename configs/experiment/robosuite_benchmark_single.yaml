# @package _global_
# One policy per task for the benchmark in the paper's regime (a grid with `policies:` trains this once per
# task and training seed, with env.task and that task's overrides): the single-task defaults of `make demo`
# (100 scripted demos, low-dim state, the MLP flow-matching head, 60 epochs), every 10 epochs a checkpoint
# to choose from on pilot states, and no rollouts during training: scripts/benchmark.py evaluates, paired.
#   python scripts/train.py experiment=robosuite_benchmark_single env.task=Stack seed=0
defaults:
  - override /env: lift_lowdim
  - override /model: flow_mlp
  - override /strategy: [fixed_sweep, ensemble, ema, bid, aac]
task_name: robosuite_benchmark_single
data:
  num_demos: 100
  batch_size: 256
trainer:
  max_epochs: 60
callbacks:
  rollout_eval: null
  model_checkpoint:
    filename: "epoch_{epoch:03d}"
    save_top_k: -1          # keep every checkpoint the period writes: the pilot chooses among them
    every_n_epochs: 10
    monitor: null
