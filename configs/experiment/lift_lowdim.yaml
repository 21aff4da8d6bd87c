# @package _global_
# The embedded default, stated explicitly: Lift, low-dim state, fixed h=16 vs h=4.
defaults:
  - override /env: lift_lowdim
  - override /model: flow_mlp
task_name: lift_lowdim
