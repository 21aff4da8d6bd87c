# @package _global_
# The paper's whole LIBERO table (issue #39): all four suites, one language-conditioned policy per suite
# (experiment=libero_<suite>: frozen MiniLM instruction tokens plus the state of every object of the suite's
# scenes in one fixed layout, so nothing in the state names the task; the MLP flow head), 2 training seeds,
# 50 scripted demonstrations per task. One policy per suite, as in the first LIBERO run: each suite's scenes
# get a layout of their own, and a suite's training stays a 10-25 min job on one core here, where one policy
# for 40 tasks would be one 1-2 h job per seed that must wait for all four collections.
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
policies:
  libero_spatial: [experiment=libero_spatial]
  libero_object: [experiment=libero_object]
  libero_goal: [experiment=libero_goal]
  libero_10: [experiment=libero_10]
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
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_059.ckpt
  instruction_object:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_059.ckpt
  instruction_goal:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_goal-0, libero_goal-1, libero_goal-2, libero_goal-3, libero_goal-4, libero_goal-5, libero_goal-6, libero_goal-7, libero_goal-8, libero_goal-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_059.ckpt
  instruction_long:   # the last checkpoint at h = 16, each task's instruction and the next task's
    strategies: [fixed_h16]
    tasks: [libero_10-0, libero_10-1, libero_10-2, libero_10-3, libero_10-4, libero_10-5, libero_10-6, libero_10-7, libero_10-8, libero_10-9]
    conditions: [nominal, wrong_instruction]
    train_seeds: [0, 1]
    noise_seeds: [0]
    episodes: 5
    seed_set: pilot
    checkpoint: epoch_059.ckpt
