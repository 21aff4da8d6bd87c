# @package _global_
# The DiT head on LIBERO's low-dim state: the secondary row of issue #27 ("the DiT head on low-dim is a
# secondary row where time allows"). grid=libero's recipe with model=groot_small (the GR00T N1.5-structured
# DiT flow head at CPU size), one training seed per suite, and the first 20 of each task's official init
# states, which the registered MLP run's episodes 0-19 of each block start from too, so the two heads
# compare state by state.
# Exploratory, not registered: no pilot of its own. It takes grid=libero's pilot choices as they are (epoch
# 59, fixed h = 8, aac_pilot's alpha 1.5 / first), which were chosen for the MLP head, so it answers "do the
# MLP's registered arms order the same on the DiT head?", not "what is best for the DiT head?".
#   python scripts/benchmark.py grid=libero_dit perf=false
# Not run here: on this 2-core CPU its training is the cost. Measured on 2026-12-17 (batch 256, one
# torch thread, 217 steps per epoch on libero_object): 0.68 steps/s alone, 0.38 with both suites side by
# side, so 60 epochs take about 5.3 h per suite alone (the MLP head's take 13-18 s per epoch); a py-spy
# profile puts 38% of a step in the DiT's forward and 61% in its backward. Train it on a GPU machine (add
# trainer=gpu to train_overrides; not measured here). Its 1,200 rollouts, at the MLP run's measured pace
# (about 5 s per episode per core), take about 50 min on 2 cores.
grid_name: libero_dit
experiment: libero_spatial  # each policy names its own below
reference_grid: null
num_envs: 5
perf: false
fixed_caps: true
checkpoint_band: [0.0, 1.0]
train_overrides: [callbacks.rollout_eval=null]
# the state is wider than groot_small's max_state_dim (64, GR00T's own): proprioception 8 + object-state
# 81 (spatial) or 121 (object), so each policy pads to its own width's next multiple of 32
policies:
  libero_spatial: [experiment=libero_spatial, model=groot_small, model.policy.head.max_state_dim=96]
  libero_object: [experiment=libero_object, model=groot_small, model.policy.head.max_state_dim=160]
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
parts:
  main_spatial:           # the first 20 official init states of every task, training seed 0
    strategies: [fixed_h16, fixed_h8, aac_pilot]
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: main
    initial_states: official
  main_object:
    strategies: [fixed_h16, fixed_h8, aac_pilot]
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0]
    episodes: 20
    seed_set: main
    initial_states: official
primary: []               # exploratory: the report's paired comparisons, no registered tests
choices:                  # grid=libero's, chosen on its pilot for the MLP head (not re-chosen here)
  checkpoints: {libero_spatial-0: epoch_059.ckpt, libero_spatial-1: epoch_059.ckpt, libero_spatial-2: epoch_059.ckpt, libero_spatial-3: epoch_059.ckpt, libero_spatial-4: epoch_059.ckpt, libero_spatial-5: epoch_059.ckpt, libero_spatial-6: epoch_059.ckpt, libero_spatial-7: epoch_059.ckpt, libero_spatial-8: epoch_059.ckpt, libero_spatial-9: epoch_059.ckpt, libero_object-0: epoch_059.ckpt, libero_object-1: epoch_059.ckpt, libero_object-2: epoch_059.ckpt, libero_object-3: epoch_059.ckpt, libero_object-4: epoch_059.ckpt, libero_object-5: epoch_059.ckpt, libero_object-6: epoch_059.ckpt, libero_object-7: epoch_059.ckpt, libero_object-8: epoch_059.ckpt, libero_object-9: epoch_059.ckpt}
  dropped: {}
  best_fixed_h: {libero_spatial-0: fixed_h8, libero_spatial-1: fixed_h8, libero_spatial-2: fixed_h8, libero_spatial-3: fixed_h8, libero_spatial-4: fixed_h8, libero_spatial-5: fixed_h8, libero_spatial-6: fixed_h8, libero_spatial-7: fixed_h8, libero_spatial-8: fixed_h8, libero_spatial-9: fixed_h8, libero_object-0: fixed_h8, libero_object-1: fixed_h8, libero_object-2: fixed_h8, libero_object-3: fixed_h8, libero_object-4: fixed_h8, libero_object-5: fixed_h8, libero_object-6: fixed_h8, libero_object-7: fixed_h8, libero_object-8: fixed_h8, libero_object-9: fixed_h8}
  strategy_params:
    aac_pilot: {alpha: 1.5, execute: first}
published:                # the paper's Table 1, LIBERO columns (the report sets them beside ours)
  source: "AAC paper (../shared/paper/adaptive-action-chunking.tex), Table 1, LIBERO columns"
  note: >-
    Theirs: GR00T N1.5 (Eagle-2 VLM, cameras) fine-tuned on LIBERO's 50 human demonstrations per task, all
    four suites jointly, 50 rollouts per task, one policy. Ours: MiniLM instruction tokens plus low-dim state
    (proprioception and the named objects' poses) into the DiT flow head (GR00T N1.5's structure at CPU
    size, model=groot_small), one policy per suite trained on 50 scripted demonstrations per task, 1
    training seed, the first 20 of the official initial states per task.
  rates:
    libero_spatial: {fixed_h2: 93.6, fixed_h4: 94.0, fixed_h8: 92.0, fixed_h12: 93.0, fixed_h16: 93.6, aac: 94.4}
    libero_object: {fixed_h2: 93.6, fixed_h4: 95.4, fixed_h8: 97.8, fixed_h12: 97.6, fixed_h16: 97.2, aac: 98.6}
  average: {fixed_h16: 94.1, fixed_h8 (best fixed): 94.7, aac: 95.0}   # over Spatial, Long, Object, Goal
