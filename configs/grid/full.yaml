# @package _global_
# The whole grid, for a machine with many cores (jobs=16): every strategy on five tasks in all three
# conditions (Door has no free object to displace), 3 training seeds x 4 noise seeds x 25 initial states
# = 300 paired episodes per cell; the AAC ablations (N, alpha) on every task.
grid_name: full
experiment: robosuite_benchmark_groot
parts:
  main:
    strategies: [fixed_sweep, ensemble, ema, bid, aac, rtc]
    tasks: [Lift, Stack, PickPlaceCan, Door, NutAssemblyRound]
    conditions: [nominal, ood_init]
    train_seeds: [0, 1, 2]
    noise_seeds: [0, 1, 2, 3]
    episodes: 25
  displaced:
    strategies: [fixed_sweep, ensemble, ema, bid, aac, rtc]
    tasks: [Lift, Stack, PickPlaceCan, NutAssemblyRound]
    conditions: [displaced]
    train_seeds: [0, 1, 2]
    noise_seeds: [0, 1, 2, 3]
    episodes: 25
  ablation:
    strategies: [aac_ablation]
    tasks: [Lift, Stack, PickPlaceCan, Door, NutAssemblyRound]
    conditions: [nominal]
    train_seeds: [0, 1, 2]
    noise_seeds: [0, 1, 2, 3]
    episodes: 25
