# @package _global_
# Lift from pixels with a real pretrained vision tower: the frozen ImageNet MobileNetV2 (front and wrist
# camera rendered at 84 px, encoded at 96 px, features cached once) and the frozen MiniLM for the
# instruction, proprioception as the only state (the cube is seen, not given), the GR00T-structured DiT head.
#   python scripts/train.py experiment=lift_vision
#   python scripts/train.py experiment=lift_vision model.policy.encoder.pretrained=false   # random tower
# Rollouts during training: h = 16 only, 20 episodes at epochs 30 and 60 (pixel rollouts render two cameras
# per step, ~10x the low-dim cost); checkpoints/best_success.ckpt follows them. Compare the strategies with
# grid=lift_vision (configs/grid/), on the main seed set, which these training rollouts never see.
defaults:
  - /model/encoder@model.policy.encoder: mobilenet_minilm
  - override /env: robosuite_vision
  - override /model: groot_small
  - override /strategy: [fixed]
task_name: lift_vision
data:
  dataset_path: ${paths.data_dir}/demos/${env.task}_cameras${env.image_size}.hdf5   # the rollout env's cameras
  obs_keys: [eef_pos, eef_quat, gripper_qpos]
  num_demos: 100
model:
  policy:
    state_keys: [eef_pos, eef_quat, gripper_qpos]
    head:
      vl_position_embedding: true   # which camera and which cell a MobileNet token came from
trainer:
  max_epochs: 60
callbacks:
  rollout_eval:
    num_episodes: 20
    every_n_epochs: 30
    video_episodes: 1
