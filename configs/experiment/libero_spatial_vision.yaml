# @package _global_
# libero_spatial from pixels, the GPU recipe: agentview and wrist cameras at 128 px (flipped on both axes as
# the AAC authors do), the frozen ImageNet MobileNetV2 per camera and the frozen MiniLM for the
# instruction, proprioception as the only state (the bowl and the plate are seen, not given), the DiT head.
#   python scripts/train.py experiment=libero_spatial_vision trainer=gpu
# On a CPU this renders two cameras per step (~3-5 steps/s): tests/test_libero_pipeline.py trains it for a
# few steps on 2 demos and rolls out 2 episodes.
defaults:
  - libero_spatial
  - /model/encoder@model.policy.encoder: mobilenet_minilm
  - override /model: groot_small
  - _self_
task_name: libero_spatial_vision
env:
  cameras: [agentview, robot0_eye_in_hand]
  image_size: 128
data:
  dataset_path: ${paths.data_dir}/demos/{task}_cameras${env.image_size}.hdf5   # the rollout env's cameras
  obs_keys: [eef_pos, eef_axisangle, gripper_qpos]
model:
  policy:
    state_keys: [eef_pos, eef_axisangle, gripper_qpos]
    encoder:
      image_size: 128
      max_text_tokens: 24
    head:
      vl_position_embedding: true
callbacks:
  rollout_eval:
    num_episodes: 10
    every_n_epochs: 30
    video_episodes: 1
