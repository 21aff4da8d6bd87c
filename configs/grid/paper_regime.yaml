# @package _global_
# The benchmark in the paper's regime (../shared/docs/benchmark-protocol.md): one single-task policy per
# task, pilot states to choose checkpoints (50-90% at h = 16), caps, the best fixed h and the tuned AAC arm,
# then a registered main run on disjoint seeds: 160 paired initial states per (task, condition) cell. The
# order of work (each step resumable; the pilot never sees a main state):
#   1. train, and sweep the checkpoints at h = 16 on the pilot states:
#      python scripts/benchmark.py grid=paper_regime only=[pilot_e09,pilot_e19,pilot_e29,pilot_e39,pilot_e49,pilot_e59] perf=false
#   2. put the sweep's `checkpoints` (and `dropped`) from `choose=true` into `choices`, then every strategy on
#      the pilot states at those checkpoints: ... only=[pilot] perf=false
#   3. the rest of `choices` from `choose=true` (best fixed h, aac_pilot's alpha / execute), then write the
#      registration (refused unless caps and choices follow from the pilot records):
#      python scripts/benchmark.py grid=paper_regime register=true registration=docs/preregistration.md
#   4. commit it, then the main run, checked against it:
#      python scripts/benchmark.py grid=paper_regime registration=docs/preregistration.md
grid_name: paper_regime
experiment: robosuite_benchmark_single
reference_grid: null      # nothing to compare the grid table with: this grid is its own design
policies:                 # task -> its extra scripts/train.py overrides (tuned on pilot states only)
  Lift: []
  Door: []
  Stack: []
  PickPlaceCan: [trainer.max_epochs=120]   # 45% at h = 16 after 60 epochs, still rising: trained twice as long
  NutAssemblyRound: []
pilot_caps: &pilot_caps   # the pilot's: far above the first pilot's successes (Stack 284 of 300, PickPlaceCan 372 of 400)
  Lift: 200
  Door: 400
  Stack: 600
  PickPlaceCan: 700
  NutAssemblyRound: 700
caps:                     # the main run's: max(2 x median, 1.2 x longest) of the pilot's successes (choose=true)
  Lift: 120
  Door: 260
  Stack: 720               # the pilot's Stack successes reach 600 (its cap): a long tail of late stacks
  PickPlaceCan: 840        # one pilot success at 699 (AAC, alpha 1.5); the median is 173
conditions:
  displaced_free:         # the object moved 3-6 cm once, steps 10-40, only while it is free (before the grasp)
    displace_prob: 1.0
    displace_distance: [0.03, 0.06]
    displace_window: [10, 40]
    displace_only_if_free: true
pilot_sweep: &sweep       # the checkpoint sweep: base success at h = 16, one part per checkpoint
  strategies: [fixed_h16]
  tasks: [Lift, Door, Stack, PickPlaceCan]
  conditions: [nominal]
  train_seeds: [0]
  noise_seeds: [0]
  episodes: 20
  seed_set: pilot
  caps: *pilot_caps
parts:
  pilot_e09: {<<: *sweep, tasks: [Lift], checkpoint: epoch_009.ckpt}
  pilot_e19: {<<: *sweep, tasks: [Lift, Door, Stack], checkpoint: epoch_019.ckpt}
  pilot_e29: {<<: *sweep, tasks: [Lift], checkpoint: epoch_029.ckpt}
  pilot_e39: {<<: *sweep, tasks: [Lift, Door, Stack, PickPlaceCan, NutAssemblyRound], checkpoint: epoch_039.ckpt}
  pilot_e49: {<<: *sweep, tasks: [Lift], checkpoint: epoch_049.ckpt}
  pilot_e59: {<<: *sweep, tasks: [Lift, Door, Stack, PickPlaceCan, NutAssemblyRound], checkpoint: epoch_059.ckpt}
  pilot_e79: {<<: *sweep, tasks: [PickPlaceCan], checkpoint: epoch_079.ckpt}
  pilot_e99: {<<: *sweep, tasks: [PickPlaceCan], checkpoint: epoch_099.ckpt}
  pilot_e119: {<<: *sweep, tasks: [PickPlaceCan], checkpoint: epoch_119.ckpt}
  pilot:                  # every strategy at the chosen checkpoints, and the candidates of the tuned AAC arm
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_tune]
    tasks: [Lift, Door, Stack, PickPlaceCan]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: pilot
    caps: *pilot_caps
  main:                   # aac_pilot: the secondary arm with alpha / execute chosen on the pilot
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_pilot]
    tasks: [Lift, Door, Stack, PickPlaceCan]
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
primary:                  # over the main seed set's cells (nominal and displaced_free)
  - {name: P1, comparison: aac - fixed_h16}
  - {name: P2, comparison: aac - best_fixed_pilot}
choices:                  # from `choose=true` on the pilot records (register=true refuses anything else)
  checkpoints:
    Door: epoch_039.ckpt
    Lift: epoch_029.ckpt
    PickPlaceCan: epoch_079.ckpt
    Stack: epoch_059.ckpt
  dropped:
    NutAssemblyRound: 'no checkpoint within 50%-90% at fixed_h16 (pilot: epoch_039.ckpt 5%, epoch_059.ckpt 15%); dropped'
  best_fixed_h:
    Door: fixed_h4
    Lift: fixed_h8
    PickPlaceCan: fixed_h16
    Stack: fixed_h16
  strategy_params:
    aac_pilot:
      alpha: 1.5
      execute: first
