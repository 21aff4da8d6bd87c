# What AAC's action entropy measures (vla.eval.entropy_probe): E(t) of each checkpoint's N samples on the
# same demonstration states, per gripper phase, at several numbers of flow steps.
#   python scripts/entropy_probe.py dataset=data/demos/Lift.hdf5 '+checkpoints={mlp: path/to/last.ckpt}'
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: entropy_probe
checkpoints: {}          # label -> checkpoint path (each probed on the same states)
dataset: ???             # the robomimic HDF5 whose states are probed
num_states: 256
num_samples: 20          # N, as AAC
flow_steps: [1, 4, 16]   # Euler steps of the sampler (the policies train with 4)
seed: 0
title: Entropy probe
out_dir: ${paths.log_dir}/entropy_probe
progress: true

hydra:
  run:
    dir: ${out_dir}
