# @package _global_
# Lift from pixels (issue #15): experiment=lift_vision (the frozen pretrained MobileNetV2 per camera, MiniLM,
# the DiT head) trained once, then every strategy paired on 100 initial states of the main seed set, in four
# resumable blocks of 25. The training rollouts (seed 0, h = 16) picked nothing here: the blocks' states
# come from the main seed set's roots (vla.protocol), disjoint from theirs.
#   python scripts/benchmark.py grid=lift_vision perf=false
#   python scripts/benchmark.py grid=lift_vision_random perf=false     # the same tower, random weights
#   python scripts/compare_runs.py outputs/benchmark/lift_vision outputs/benchmark/lift_vision_random \
#       --strategy fixed_h16 --labels pretrained random
# The machine measurements of the pixel policy (the default perf jobs measure the low-dim encoder):
#   python scripts/bench_train.py --encoder mobilenet_minilm --steps 30
#   python scripts/bench_inference.py --ckpt outputs/benchmark/lift_vision/train/seed0/checkpoints/last.ckpt \
#       --samples 1,20 --threads 1 env=robosuite_vision
grid_name: lift_vision
experiment: lift_vision
reference_grid: null          # its own design: nothing to compare the grid table with
train_overrides: [callbacks.rollout_eval=null]   # the grid evaluates last.ckpt, paired; no training rollouts
eval_overrides: [env=robosuite_vision]
caps:
  Lift: 120                   # the low-dim paper_regime cap: 2x the pilots' median success and more
parts:
  main:
    strategies: [fixed_main, ensemble, ema, bid, aac, relative]
    tasks: [Lift]
    conditions: [nominal]
    train_seeds: [0]
    noise_seeds: [0, 1, 2, 3]
    episodes: 25
    seed_set: main
