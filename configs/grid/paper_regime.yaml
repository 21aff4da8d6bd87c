# @package _global_
# The benchmark in the paper's regime (../shared/docs/benchmark-protocol.md): one single-task policy per
# task, pilot states to choose checkpoints (50-90% at h = 16), caps and the best fixed h, then a registered
# main run on disjoint seeds: 160 paired initial states per (task, condition) cell. The order of work:
#   1. python scripts/benchmark.py grid=paper_regime '~parts.main' '~parts.main_displaced'   # train + pilot
#   2. set `choices` (checkpoints, best_fixed_h) and `horizons` from the pilot report, then write
#      docs/preregistration.md: python scripts/benchmark.py grid=paper_regime register=true \
#          registration=docs/preregistration.md
#   3. commit it, then the main run, checked against it:
#      python scripts/benchmark.py grid=paper_regime registration=docs/preregistration.md
grid_name: paper_regime
experiment: robosuite_benchmark_single
policies:                 # task -> its extra scripts/train.py overrides (tuned on pilot states only)
  Lift: []
  Door: []
  Stack: []
  PickPlaceCan: []
  NutAssemblyRound: []
conditions:
  displaced_free:         # the object moved 3-6 cm once, steps 10-40, only while it is free (before the grasp)
    displace_prob: 1.0
    displace_distance: [0.03, 0.06]
    displace_window: [10, 40]
    displace_only_if_free: true
parts:
  pilot:
    strategies: [fixed_main, ensemble, ema, bid, aac]
    tasks: [Lift, Door, Stack, PickPlaceCan, NutAssemblyRound]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: pilot
  main:                   # aac_pilot: the secondary arm with alpha / execute chosen on the pilot
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_pilot]
    tasks: [Lift, Door, Stack, PickPlaceCan, NutAssemblyRound]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 40
    seed_set: main
  main_displaced:
    strategies: [fixed_main, ensemble, ema, bid, aac]
    tasks: [Lift, Stack]
    conditions: [displaced_free]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 40
    seed_set: main
  ablation:               # secondary: N in {1, 5, 10, 20, 40} and alpha, 100 pairs per variant on Lift
    strategies: [aac_ablation]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 25
    seed_set: main
primary:
  - {name: P1, comparison: aac - fixed_h16}
  - {name: P2, comparison: aac - best_fixed_pilot}
choices: {}               # filled from the pilot: {checkpoints: {task: epoch_NNN.ckpt}, best_fixed_h: {task: fixed_hN}}
