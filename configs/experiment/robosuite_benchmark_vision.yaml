# @package _global_
# The benchmark's policy from pixels: the GR00T-style DiT head on a frozen SigLIP (front and wrist camera,
# then the instruction's tokens), five tasks. For a GPU machine with the SigLIP weights in a local folder
# (model.policy.encoder.model=path/to/siglip); demos are collected with images into their own files.
defaults:
  - robosuite_benchmark_groot
  - /model/encoder@model.policy.encoder: siglip
  - override /env: robosuite_vision
task_name: robosuite_benchmark_vision
data:
  dataset_path: ${paths.data_dir}/demos/{task}_cameras84.hdf5
  obs_keys: [eef_pos, eef_quat, gripper_qpos]
model:
  policy:
    state_keys: [eef_pos, eef_quat, gripper_qpos]
trainer:
  accelerator: gpu
  precision: bf16-mixed
