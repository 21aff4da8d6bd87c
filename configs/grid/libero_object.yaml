# @package _global_
# libero_object under the AAC authors' LIBERO protocol (vla.envs.libero): one policy for the suite's 10
# tasks (experiment=libero_object), 2 training seeds, every official init state of every task in the main
# run. The order of work (../shared/docs/benchmark-protocol.md; each step resumable):
#   1. train both seeds and run every strategy on pilot states (LIBERO's sampler, never an official state):
#      python scripts/benchmark.py grid=libero_object only=[pilot] perf=false
#   2. `choose=true` prints the best fixed h and AAC's tuned arm from the pilot; put them in `choices`, then
#      write the registration and commit it before the first main episode:
#      python scripts/benchmark.py grid=libero_object register=true registration=docs/libero/preregistration.md
#   3. the main run: python scripts/benchmark.py grid=libero_object registration=docs/libero/preregistration.md
# Caps are the suite's (the authors' client), not fitted to the pilot.
# STATUS: the pilot has not run yet; `choices` is empty and nothing is registered.
grid_name: libero_object
experiment: libero_object
reference_grid: null
num_envs: 5
train_overrides: [callbacks.rollout_eval=null]   # the grid evaluates, not the training run
horizons:
  libero_object-0: 280
  libero_object-1: 280
  libero_object-2: 280
  libero_object-3: 280
  libero_object-4: 280
  libero_object-5: 280
  libero_object-6: 280
  libero_object-7: 280
  libero_object-8: 280
  libero_object-9: 280
parts:
  pilot:                  # every strategy on 10 sampled states per task and training seed
    strategies: [fixed_main, ensemble, ema, bid, aac, aac_tune]
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 10
    seed_set: pilot
  main:                   # the official 50 init states of every task, under each training seed
    strategies: [fixed_h16, fixed_main, ensemble, ema, bid, aac]
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 50
    seed_set: main
    initial_states: official
primary:                  # stratified sign-flip over task x training-seed cells
  - {name: P1, comparison: aac - fixed_h16}
  - {name: P2, comparison: aac - best_fixed_pilot}
  - {name: P3, comparison: aac - ensemble}
choices: {}
