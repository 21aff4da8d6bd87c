# @package _global_
# The DiT head on Lift, the named secondary cell of the paper-regime benchmark (issue #13): the same recipe
# as grid=paper_regime with the GR00T-structured DiT head (model=groot_small), its own checkpoint sweep and
# pilot, its own registration, and a main run on the same main-seed-set states as paper_regime's Lift cell
# (so the two heads can be paired state by state). Same order of work as configs/grid/paper_regime.yaml:
#   python scripts/benchmark.py grid=paper_regime_dit only=[pilot_e19,pilot_e29,pilot_e39,pilot_e59] perf=false
#   python scripts/benchmark.py grid=paper_regime_dit choose=true        # -> choices.checkpoints, then only=[pilot]
#   python scripts/benchmark.py grid=paper_regime_dit register=true registration=docs/preregistration_dit.md
#   python scripts/benchmark.py grid=paper_regime_dit registration=docs/preregistration_dit.md
grid_name: paper_regime_dit
experiment: robosuite_benchmark_single
reference_grid: null
policies:
  Lift: [model=groot_small]
pilot_caps: &pilot_caps
  Lift: 200
horizons:                 # set from the pilot's successes (choose=true)
  Lift: 200
conditions: {}
pilot_sweep: &sweep
  strategies: [fixed_h16]
  tasks: [Lift]
  conditions: [nominal]
  train_seeds: [0]
  noise_seeds: [0]
  episodes: 20
  seed_set: pilot
  horizons: *pilot_caps
parts:
  pilot_e19: {<<: *sweep, checkpoint: epoch_019.ckpt}
  pilot_e29: {<<: *sweep, checkpoint: epoch_029.ckpt}
  pilot_e39: {<<: *sweep, checkpoint: epoch_039.ckpt}
  pilot_e59: {<<: *sweep, checkpoint: epoch_059.ckpt}
  pilot:
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_tune]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: pilot
    horizons: *pilot_caps
  main:
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_pilot]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 40
    seed_set: main
primary:                  # secondary to the paper-regime benchmark; tested here as its own family
  - {name: P1, comparison: aac - fixed_h16}
  - {name: P2, comparison: aac - best_fixed_pilot}
choices: {}
