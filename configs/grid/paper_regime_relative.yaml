# @package _global_
# Ours (issue #14: RelativeChunking, vla.inference.relative) against AAC, the best fixed h, h = 16 and
# ensembling, as a second registration on top of grid=paper_regime: the same root, so the same trained
# policies, pilot-chosen checkpoints and caps; its own pilot part tunes tau / execute, and one
# confirmatory part runs on the `confirm` seed set, which no other part has drawn from.
#   1. the candidates on the pilot states (the paper_regime pilot's states and checkpoints):
#      python scripts/benchmark.py grid=paper_regime_relative only=[pilot_relative] perf=false report_seed_set=pilot
#      (report_seed_set=pilot: the report tables the pilot states, never paper_regime's main states)
#   2. put `choices.strategy_params.relative_pilot` from `choose=true` below, then register and commit:
#      python scripts/benchmark.py grid=paper_regime_relative register=true registration=docs/preregistration_relative.md
#   3. the confirmatory run and its report (the confirm seed set only):
#      python scripts/benchmark.py grid=paper_regime_relative registration=docs/preregistration_relative.md only=[confirm_relative] perf=false report_seed_set=confirm report_dir=docs/confirm_relative
#      (docs/confirm_relative/records holds the confirm and pilot parts and this grid's grid.json: to resume
#      from it, copy its part folders under the root and its grid.json / invocations.json into meta_dir,
#      never onto the root's own grid.json, which is paper_regime's)
defaults:
  - paper_regime
  - _self_
grid_name: paper_regime_relative
root: ${paths.log_dir}/benchmark/paper_regime
caps:                     # paper_regime's caps, Lift raised to what the relative pilot's successes need (choose=true)
  Lift: 140
  Door: 260
  Stack: 720
  PickPlaceCan: 840
choices:                  # paper_regime's choices (inherited) and ours' tuned arm, from choose=true on pilot_relative
  strategy_params:
    relative_pilot:       # relative_tune_t1_first: 77.5% task-averaged on the pilot (medoid, tau 1: 66.3%; AAC 76.3%)
      tau: 1.0
      execute: first
meta_dir: ${root}/grids/${grid_name}   # its own grid.json and invocations.json: paper_regime's registration stays
report_dir: ${meta_dir}/report
parts:
  pilot_relative:         # the candidates, on the pilot states at the chosen checkpoints (pilot caps)
    strategies: [relative, relative_tune]
    tasks: [Lift, Door, Stack, PickPlaceCan]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: pilot
    caps: {Lift: 200, Door: 400, Stack: 600, PickPlaceCan: 700}
  confirm_relative:       # 5 x 40 = 200 fresh pairs per task, 800 pooled (the issue's >= 800)
    strategies: [relative_pilot, aac, fixed_main, ensemble]
    tasks: [Lift, Door, Stack, PickPlaceCan]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3, 4]
    episodes: 40
    seed_set: confirm
primary:                  # over the confirm seed set's cells (report_seed_set=confirm)
  - {name: C1, comparison: relative_pilot - aac}
  - {name: C2, comparison: relative_pilot - best_fixed_pilot}
  - {name: C3, comparison: relative_pilot - ensemble}
  - {name: C4, comparison: relative_pilot - fixed_h16}   # the paper's baseline
