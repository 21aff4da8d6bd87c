# @package _global_
# The paper's whole LIBERO table (issue #39): all four suites, one language-conditioned policy per suite
# (experiment=libero_<suite>: frozen MiniLM instruction tokens plus the state of every object of the suite's
# scenes in one fixed layout, so nothing in the state names the task; the MLP flow head), 2 training seeds,
# 50 scripted demonstrations per task, 120 epochs (the budget below). One policy per suite, as in the first
# LIBERO run: each suite's scenes get a layout of their own, and a suite's training stays a 25-65 min job on
# one core here, where one policy for 40 tasks would be a 2-4 h job per seed that waits for all four
# collections.
# Caps are the authors' (220 / 280 / 300 / 520 steps, the 10 wait steps included), not fitted.
# The order of work (../shared/docs/benchmark-protocol.md; each step resumable; no pilot part sees an
# official state):
#   1. each suite's demonstrations (docs/libero/README.md), then its policies and the instruction check on
#      pilot states, a suite at a time as its data are there:
#      python scripts/benchmark.py grid=libero4 only=[instruction_goal] jobs=1
#      The check runs h = 16 with each task's own instruction (`nominal`) and with the next task's of the
#      same suite (`wrong_instruction`), on the same states: a policy that reads its instruction fails the
#      wrong one.
#   2. the checkpoint sweep, the pilot of fixed h in {2, 4, 8, 12, 16}, AAC and its tuned arm, the choices,
#      the registration and the main run follow grid=libero's steps; they are not in this file yet.
grid_name: libero4
experiment: libero_spatial  # each policy names its own below
reference_grid: null
num_envs: 5
perf: false               # LIBERO's speed is measured in docs/libero, not by the robosuite Performance section
fixed_caps: true
checkpoint_band: [0.0, 1.0]
train_overrides: [callbacks.rollout_eval=null]   # the grid evaluates, not the training run
conditions:
  wrong_instruction:      # the next task's instruction in the same suite; the scene and its states unchanged
    instruction_shift: 1
# The training budget, decided on pilot states before registering (#39 item 3; docs/libero/README.md, "The
# training budget"): at 60 epochs 25 of the 40 tasks were under 50% at h = 16. On 10 pilot states per task
# (noise seed 1, training seed 0), 120 epochs against 60: libero_goal 60% against 45% (+15 pp over 10
# tasks), libero_spatial 57% against 44% (+13 pp; tasks inside 50-90% 4 -> 7); 25 demonstrations instead
# of 50 lost 10 pp on libero_goal. So every suite trains 120 epochs on LIBERO's 50 demonstrations per task.
policies:
  libero_spatial: [experiment=libero_spatial, trainer.max_epochs=120]
  libero_object: [experiment=libero_object, trainer.max_epochs=120]
  libero_goal: [experiment=libero_goal, trainer.max_epochs=120]
  libero_10: [experiment=libero_10, trainer.max_epochs=120]
policy_tasks:
  libero_spatial: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9]
  libero_object: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
  libero_goal: [libero_goal-0, libero_goal-1, libero_goal-2, libero_goal-3, libero_goal-4, libero_goal-5, libero_goal-6, libero_goal-7, libero_goal-8, libero_goal-9]
  libero_10: [libero_10-0, libero_10-1, libero_10-2, libero_10-3, libero_10-4, libero_10-5, libero_10-6, libero_10-7, libero_10-8, libero_10-9]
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
  libero_goal-0: 300
  libero_goal-1: 300
  libero_goal-2: 300
  libero_goal-3: 300
  libero_goal-4: 300
  libero_goal-5: 300
  libero_goal-6: 300
  libero_goal-7: 300
  libero_goal-8: 300
  libero_goal-9: 300
  libero_10-0: 520
  libero_10-1: 520
  libero_10-2: 520
  libero_10-3: 520
  libero_10-4: 520
  libero_10-5: 520
  libero_10-6: 520
  libero_10-7: 520
  libero_10-8: 520
  libero_10-9: 520
parts:
  instruction_spatial:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [1]      # pilot states of its own: the sweep's (noise seed 0) stay the sweep's
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_119.ckpt
  instruction_object:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [1]      # pilot states of its own: the sweep's (noise seed 0) stay the sweep's
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_119.ckpt
  instruction_goal:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_goal-0, libero_goal-1, libero_goal-2, libero_goal-3, libero_goal-4, libero_goal-5, libero_goal-6, libero_goal-7, libero_goal-8, libero_goal-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [1]      # pilot states of its own: the sweep's (noise seed 0) stay the sweep's
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_119.ckpt
  instruction_long:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_10-0, libero_10-1, libero_10-2, libero_10-3, libero_10-4, libero_10-5, libero_10-6, libero_10-7, libero_10-8, libero_10-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [1]      # pilot states of its own: the sweep's (noise seed 0) stay the sweep's
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_119.ckpt
  pilot_e79: &sweep       # the checkpoint sweep: success at h = 16 on 5 sampled states per task and seed
    strategies: [fixed_h16]
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9, libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9, libero_goal-0, libero_goal-1, libero_goal-2, libero_goal-3, libero_goal-4, libero_goal-5, libero_goal-6, libero_goal-7, libero_goal-8, libero_goal-9, libero_10-0, libero_10-1, libero_10-2, libero_10-3, libero_10-4, libero_10-5, libero_10-6, libero_10-7, libero_10-8, libero_10-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_079.ckpt
  pilot_e119: {<<: *sweep, checkpoint: epoch_119.ckpt}
  pilot:                  # at the chosen checkpoints: the paper's fixed h to choose from, AAC and its tuned-arm candidates
    strategies: [fixed_sweep, aac, aac_tune]
    tasks: [libero_spatial-0, libero_spatial-1, libero_spatial-2, libero_spatial-3, libero_spatial-4, libero_spatial-5, libero_spatial-6, libero_spatial-7, libero_spatial-8, libero_spatial-9, libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9, libero_goal-0, libero_goal-1, libero_goal-2, libero_goal-3, libero_goal-4, libero_goal-5, libero_goal-6, libero_goal-7, libero_goal-8, libero_goal-9, libero_10-0, libero_10-1, libero_10-2, libero_10-3, libero_10-4, libero_10-5, libero_10-6, libero_10-7, libero_10-8, libero_10-9]
    conditions: [nominal]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
# The main parts (h16, each suite's best fixed h from the pilot, ensembling, AAC's tuned arm on the 50 official
# states of every task under each training seed) are added once the pilot has chosen, before registering.
unit_of_inference: task   # the mean over the 40 tasks of each task's paired difference (#39 item 5)
primary:
  - {name: P1, comparison: aac_pilot - fixed_h16}
  - {name: P2, comparison: aac_pilot - best_fixed_pilot}
  - {name: P3, comparison: aac_pilot - ensemble}
published:                # the paper's Table 1, LIBERO columns (the report sets them beside ours)
  source: "AAC paper (../shared/paper/adaptive-action-chunking.tex), Table 1, LIBERO columns"
  note: >-
    Theirs: GR00T N1.5 (Eagle-2 VLM, cameras) fine-tuned on LIBERO's 50 human demonstrations per task, all
    four suites jointly, 50 rollouts per task, one policy. Ours: MiniLM instruction tokens plus the state of
    every object of the suite's scenes (nothing in it names the task) into an MLP flow head, one policy per
    suite trained on 50 scripted demonstrations per task, 2 training seeds, the same 50 official initial
    states per task.
  rates:
    libero_spatial: {fixed_h2: 93.6, fixed_h4: 94.0, fixed_h8: 92.0, fixed_h12: 93.0, fixed_h16: 93.6, aac: 94.4}
    libero_10: {fixed_h2: 81.8, fixed_h4: 85.8, fixed_h8: 93.4, fixed_h12: 91.0, fixed_h16: 88.8, aac: 92.8}
    libero_object: {fixed_h2: 93.6, fixed_h4: 95.4, fixed_h8: 97.8, fixed_h12: 97.6, fixed_h16: 97.2, aac: 98.6}
    libero_goal: {fixed_h2: 91.6, fixed_h4: 95.2, fixed_h8: 95.4, fixed_h12: 95.2, fixed_h16: 96.8, aac: 94.2}
  average: {fixed_h16: 94.1, fixed_h8 (best fixed): 94.7, aac: 95.0}   # over Spatial, Long, Object, Goal
