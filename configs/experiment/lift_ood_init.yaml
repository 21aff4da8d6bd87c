# @package _global_
# Lift with initial cube positions drawn from twice the training range (as LIBERO-Pro's position perturbations).
task_name: lift_ood_init
callbacks:
  rollout_eval:
    perturbation:
      init_range_scale: 2.0
