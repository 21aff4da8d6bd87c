# @package _global_
# Door from pixels: experiment=lift_vision's recipe (the frozen ImageNet MobileNetV2 per camera, MiniLM,
# proprioception only, the DiT head) on the second task, where the handle's pose is seen, not given.
#   python scripts/train.py experiment=door_vision
# It collects data/demos/Door_cameras84.hdf5 first (the scripted expert, rendered); the rollouts during
# training use Door's own cap (vla.envs.tasks: 400 steps).
defaults:
  - lift_vision
  - _self_
task_name: door_vision
env:
  task: Door
