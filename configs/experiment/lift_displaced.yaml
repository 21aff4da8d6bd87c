# @package _global_
# Lift with the cube displaced once mid-episode (3-6 cm, steps 10-40), identical for every strategy:
# nominal Lift saturates (every strategy succeeds), this spreads the strategies apart.
task_name: lift_displaced
callbacks:
  rollout_eval:
    perturbation:
      displace_prob: 1.0
      displace_distance: [0.03, 0.06]
      displace_window: [10, 40]
      displace_only_if_free: false
