# @package _global_
# The GR00T-structured DiT head's named secondary cell of the paper-regime benchmark (issue #13, item 2: the
# MLP head carries the primary cells because it reaches the band on every task within the budget; the DiT
# head runs on Lift at least). The recipe of grid=paper_regime's Lift policy with model=groot_small, its own
# root, pilot and registration, and the main seed set's Lift states: the initial states of paper_regime's
# nominal Lift cell, so the two heads can be compared state by state (scripts/compare_runs.py).
#   1. the checkpoint sweep at h = 16 on the pilot states, then `choose=true`, its checkpoint into `choices`:
#      python scripts/benchmark.py grid=paper_regime_dit 'only=[pilot_e09,pilot_e19,pilot_e29,pilot_e39,pilot_e59]' perf=false
#   2. every strategy on the pilot states at that checkpoint, then `choose=true` again (best fixed h, caps):
#      python scripts/benchmark.py grid=paper_regime_dit 'only=[pilot]' perf=false
#   3. register, commit, then the main run and its report:
#      python scripts/benchmark.py grid=paper_regime_dit register=true registration=docs/preregistration_dit.md
#      python scripts/benchmark.py grid=paper_regime_dit registration=docs/preregistration_dit.md 'only=[main]' perf=false report_dir=docs/dit
grid_name: paper_regime_dit
experiment: robosuite_benchmark_single
reference_grid: null
policies:
  Lift: [model=groot_small]
pilot_caps: &pilot_caps
  Lift: 200
caps:
  Lift: 120                 # paper_regime's Lift cap; check_caps holds it against this grid's own pilot
pilot_sweep: &sweep
  strategies: [fixed_h16]
  tasks: [Lift]
  conditions: [nominal]
  train_seeds: [0]
  noise_seeds: [0]
  episodes: 20
  seed_set: pilot
  caps: *pilot_caps
parts:
  pilot_e09: {<<: *sweep, checkpoint: epoch_009.ckpt}
  pilot_e19: {<<: *sweep, checkpoint: epoch_019.ckpt}
  pilot_e29: {<<: *sweep, checkpoint: epoch_029.ckpt}
  pilot_e39: {<<: *sweep, checkpoint: epoch_039.ckpt}
  pilot_e59: {<<: *sweep, checkpoint: epoch_059.ckpt}
  pilot:
    strategies: [fixed_main, ensemble, aac]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: pilot
    caps: *pilot_caps
  main:                     # 4 x 40 = 160 pairs: the paper_regime cell's size
    strategies: [fixed_main, ensemble, aac]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 40
    seed_set: main
primary:                    # of this secondary cell (the paper_regime registration's P1 / P2, on the DiT head)
  - {name: D1, comparison: aac - fixed_h16}
  - {name: D2, comparison: aac - best_fixed_pilot}
choices: {}                 # from `choose=true` on this grid's pilot records
