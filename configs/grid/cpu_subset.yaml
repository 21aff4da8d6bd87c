# @package _global_
# The low-dim + language subset that fits ~2 h on 2 CPU cores (measured: ~55 env steps/s per evaluation
# process with 4 batched envs, two processes at once). The policy is trained on all five tasks; the nominal
# table covers four of them (NutAssemblyRound left out: the longest episodes), the out-of-distribution and
# displacement conditions only Lift (the shortest), the AAC ablations Lift displaced with one training seed.
# 2 training seeds x 3 noise seeds x 17 initial states = 102 paired episodes per main cell.
grid_name: cpu_subset
parts:
  main:
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift, Stack, PickPlaceCan, Door]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0, 1, 2]
    episodes: 17
  lift:
    strategies: [fixed_sweep, ensemble, ema, bid, aac]
    tasks: [Lift]
    conditions: [ood_init, displaced]
    train_seeds: [0, 1]
    noise_seeds: [0, 1, 2]
    episodes: 17
  ablation:
    strategies: [aac_ablation]
    tasks: [Lift]
    conditions: [displaced]
    train_seeds: [0]
    noise_seeds: [0, 1, 2]
    episodes: 17
