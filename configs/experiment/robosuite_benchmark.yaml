# @package _global_
# The benchmark's policy at CPU size: one language-conditioned flow-matching policy over five robosuite tasks
# (low-dim state, object state zero-padded to the widest; the instruction through the frozen, pretrained
# all-MiniLM-L6-v2, pooled into the MLP velocity head). On 2 CPU cores the GR00T-style DiT head trains ~4x
# slower (measured: ~1 s vs ~0.27 s per batch of 256), so the DiT variant is
# experiment=robosuite_benchmark_groot, for bigger machines. No rollouts during training:
# `scripts/benchmark.py` evaluates the saved checkpoints on the grid (configs/grid/), paired.
#   python scripts/train.py experiment=robosuite_benchmark seed=1
defaults:
  - override /model: flow_mlp
  - override /strategy: [fixed_sweep, ensemble, ema, bid, aac]
task_name: robosuite_benchmark
data:
  tasks: [Lift, Stack, PickPlaceCan, Door, NutAssemblyRound]
  dataset_path: ${paths.data_dir}/demos/{task}.hdf5
  num_demos: 100
  batch_size: 256
model:
  policy:
    state_keys: [eef_pos, eef_quat, gripper_qpos, object_state]
    encoder:              # the instruction through the frozen, pretrained all-MiniLM-L6-v2
      kind: text
      max_text_tokens: 16
trainer:
  max_epochs: 15
callbacks:
  rollout_eval: null
