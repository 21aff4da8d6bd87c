# @package _global_
# LIBERO-Spatial and LIBERO-Object under the AAC authors' LIBERO protocol (vla.envs.libero): one
# language-conditioned policy per suite (experiment=libero_spatial / libero_object), 2 training seeds,
# and a registered main run on every official init state of every task. The order of work
# (../shared/docs/benchmark-protocol.md; each step resumable, and the pilot never sees an official state):
#   1. train both suites' policies and sweep their checkpoints at h = 16 on pilot states (LIBERO's sampler):
#      python scripts/benchmark.py grid=libero only=[pilot_e39,pilot_e59] perf=false
#   2. `choose=true` prints the chosen checkpoints; put them in `choices`, then every pilot arm at them:
#      python scripts/benchmark.py grid=libero only=[pilot] perf=false
#   3. `choose=true` again gives the best fixed h per suite and aac_pilot's alpha / execute: put them in
#      `choices` and each suite's best h in its main part, then register and commit before the main run:
#      python scripts/benchmark.py grid=libero register=true registration=docs/libero/preregistration.md
#   4. the main run: python scripts/benchmark.py grid=libero registration=docs/libero/preregistration.md
# That first run (a state that named the task) was registered at that path; its registration and report
# now live in docs/libero/task_given/, and its grid.json still names the old path.
# Caps are the suites' (the authors' client: 220 and 280 steps with the 10 wait steps), not fitted.
grid_name: libero
experiment: libero_spatial  # each policy names its own below
reference_grid: null
num_envs: 5
perf: false               # the Performance section measures the robosuite envs; LIBERO's speed is in docs/libero
fixed_caps: true
checkpoint_band: [0.0, 1.0]   # the issue's rule: the checkpoint with the highest pilot success at h = 16
train_overrides: [callbacks.rollout_eval=null]   # the grid evaluates, not the training run
policies:
  libero_spatial: [experiment=libero_spatial]
  libero_object: [experiment=libero_object]
policy_tasks:
  libero_spatial: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9]
  libero_object: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
caps:
  libero_spatial-0: 220
  libero_spatial-1: 220
  libero_spatial-2: 220
  libero_spatial-3: 220
  libero_spatial-4: 220
  libero_spatial-5: 220
  libero_spatial-6: 220
  libero_spatial-7: 220
  libero_spatial-8: 220
  libero_spatial-9: 220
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
pilot_sweep: &sweep       # the checkpoint sweep: success at h = 16 on 5 sampled states per task and seed
  strategies: [fixed_h16]
  tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9, libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
  conditions: [nominal]
  train_seeds: [0, 1]
  noise_seeds: [0]
  episodes: 5
  seed_set: pilot
parts:
  pilot_e39: {<<: *sweep, checkpoint: epoch_039.ckpt}
  pilot_e59: {<<: *sweep, checkpoint: epoch_059.ckpt}
  pilot:                  # at the chosen checkpoints: the fixed h to choose from, AAC and its tuned-arm candidates
    strategies: [fixed_main, aac, aac_tune]
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9, libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
  main_spatial:           # the official 50 init states of every task, under each training seed
    strategies: [fixed_h16, fixed_h8, ensemble, ema, bid, aac_pilot]   # fixed_h8: the pilot's best h
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 50
    seed_set: main
    initial_states: official
  main_object:
    strategies: [fixed_h16, fixed_h8, ensemble, ema, bid, aac_pilot]   # fixed_h8: the pilot's best h
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 50
    seed_set: main
    initial_states: official
primary:                  # stratified sign-flip over task x training-seed cells (20 tasks x 2 seeds x 50)
  - {name: P1, comparison: aac_pilot - fixed_h16, cells: task_seed}
  - {name: P2, comparison: aac_pilot - best_fixed_pilot, cells: task_seed}
  - {name: P3, comparison: aac_pilot - ensemble, cells: task_seed}
choices:                  # from `choose=true` on the pilot records (vla.protocol.pilot_choices); register=true checks them
  # the checkpoint sweep at h = 16 on 5 sampled states per task and seed, pooled per suite: libero_spatial
  # 66% at epoch 39, 71% at epoch 59; libero_object 73% and 85%
  checkpoints: {libero_spatial-0: epoch_059.ckpt, libero_spatial-1: epoch_059.ckpt, libero_spatial-2: epoch_059.ckpt, libero_spatial-3: epoch_059.ckpt, libero_spatial-4: epoch_059.ckpt, libero_spatial-5: epoch_059.ckpt, libero_spatial-6: epoch_059.ckpt, libero_spatial-7: epoch_059.ckpt, libero_spatial-8: epoch_059.ckpt, libero_spatial-9: epoch_059.ckpt, libero_object-0: epoch_059.ckpt, libero_object-1: epoch_059.ckpt, libero_object-2: epoch_059.ckpt, libero_object-3: epoch_059.ckpt, libero_object-4: epoch_059.ckpt, libero_object-5: epoch_059.ckpt, libero_object-6: epoch_059.ckpt, libero_object-7: epoch_059.ckpt, libero_object-8: epoch_059.ckpt, libero_object-9: epoch_059.ckpt}
  dropped: {}
  # the pilot part at epoch 59, 10 sampled states per task (5 per training seed), pooled per suite: fixed h
  # 2 / 4 / 8 / 16 = 89 / 88 / 91 / 72% on libero_spatial, 92 / 94 / 96 / 85% on libero_object
  best_fixed_h: {libero_spatial-0: fixed_h8, libero_spatial-1: fixed_h8, libero_spatial-2: fixed_h8, libero_spatial-3: fixed_h8, libero_spatial-4: fixed_h8, libero_spatial-5: fixed_h8, libero_spatial-6: fixed_h8, libero_spatial-7: fixed_h8, libero_spatial-8: fixed_h8, libero_spatial-9: fixed_h8, libero_object-0: fixed_h8, libero_object-1: fixed_h8, libero_object-2: fixed_h8, libero_object-3: fixed_h8, libero_object-4: fixed_h8, libero_object-5: fixed_h8, libero_object-6: fixed_h8, libero_object-7: fixed_h8, libero_object-8: fixed_h8, libero_object-9: fixed_h8}
  # AAC's candidates, task-averaged over all 20 tasks: alpha 1.5 first 92.0%, the paper's alpha 3 first
  # 91.5%, alpha 1.5 mean 91.5%, alpha 3 mean 90.5%, alpha 6 first 90.5%
  strategy_params:
    aac_pilot: {alpha: 1.5, execute: first}
published:                # the paper's Table 1, LIBERO columns (the report sets them beside ours)
  source: "AAC paper (../shared/paper/adaptive-action-chunking.tex), Table 1, LIBERO columns"
  note: >-
    Theirs: GR00T N1.5 (Eagle-2 VLM, cameras) fine-tuned on LIBERO's 50 human demonstrations per task, all
    four suites jointly, 50 rollouts per task, one policy. Ours: MiniLM instruction tokens plus low-dim state
    (proprioception and the named objects' poses) into an MLP flow head, one policy per suite trained on 50
    scripted demonstrations per task, 2 training seeds, the same 50 official initial states per task.
  rates:
    libero_spatial: {fixed_h2: 93.6, fixed_h4: 94.0, fixed_h8: 92.0, fixed_h12: 93.0, fixed_h16: 93.6, aac: 94.4}
    libero_object: {fixed_h2: 93.6, fixed_h4: 95.4, fixed_h8: 97.8, fixed_h12: 97.6, fixed_h16: 97.2, aac: 98.6}
  average: {fixed_h16: 94.1, fixed_h8 (best fixed): 94.7, aac: 95.0}   # over Spatial, Long, Object, Goal
