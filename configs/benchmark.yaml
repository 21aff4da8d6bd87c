# The benchmark: train the experiment's policy once per training seed, then evaluate every checkpoint on the
# grid (conditions x training seeds x policy noise seeds, strategies paired on the same initial states) and
# write the report. Resumable: rerun the same command after an interruption.
#   python scripts/benchmark.py                       # grid=cpu_subset: fits ~2 h on 2 CPU cores
#   python scripts/benchmark.py grid=full jobs=16     # the whole grid, for a bigger machine
defaults:
  - _self_
  - paths: default
  - grid: cpu_subset
  - hydra: default

task_name: benchmark
experiment: robosuite_benchmark   # configs/experiment/<name>.yaml: the policy trained once per seed
root: ${paths.log_dir}/benchmark/${grid_name}
grid_name: ???                    # set by the grid
jobs: 2                           # train/evaluate subprocesses at once (an evaluation on one torch thread, a training on cores / jobs)
num_envs: 4                       # envs batched in one evaluation process
train_overrides: []               # extra scripts/train.py overrides, e.g. [trainer.max_epochs=10]
eval_overrides: []                # extra scripts/evaluate.py overrides
meta_dir: null                    # where grid.json and invocations.json go (null: root); a grid on another grid's root names its own
policy_source: train              # train: the grid trains its policies; remote: evaluate policies served elsewhere (`remote`)
remote: null                      # policy_source=remote: {policy: ws://host:port} (`all`: the one shared policy)
report_dir: ${root}/report        # results.md, its figures and a copy of the records
report_only: false                # true: rewrite the report from the records on disk, run nothing
perf: true                        # false: skip the Performance measurements (e.g. for a pilot)
primary: []                       # the registered primary tests, [{name: P1, comparison: aac - fixed_h16}]
choices: {}                       # values chosen on pilot states (best fixed h per task, checkpoints, alpha)
registration: null                # e.g. docs/preregistration.md: a run whose design differs is refused
register: false                   # true: write `registration` from this grid and run nothing
choose: false                     # true: print the choices the pilot records give (for the grid's `choices`)
only: []                          # run only these parts now, e.g. [pilot] (default: every part)
report_seed_set: null             # the seed set the report tables (default: main once it has records)
allow_deviations: false           # true: run a grid that deviates from its registration, listing each deviation
launcher: local                   # local: subprocesses here, `jobs` at a time; slurm: each job a SLURM job (submitit)
slurm: {}                         # submitit parameters for launcher=slurm, e.g. {timeout_min: 240, slurm_partition: gpu}
reference_grid: full              # configs/grid/<name>.yaml the report's grid table compares with (null: none)
command: ""                       # the command quoted in the report (default: this invocation)
conditions:                       # vla.envs.perturb.PerturbationConfig fields; null = nominal
  nominal: null
  ood_init:                       # initial object positions from twice the training range (LIBERO-Pro-style)
    init_range_scale: 2.0
  displaced:                      # the task object moved 3-6 cm once, steps 10-40, the same for every strategy
    displace_prob: 1.0
    displace_distance: [0.03, 0.06]
    displace_window: [10, 40]
    displace_only_if_free: false
caps:                             # rollout caps (20 Hz steps), ~1.6-2.5x the experts' mean episode length
  Lift: 100
  Stack: 160
  PickPlaceCan: 240
  Door: 200
  NutAssemblyRound: 240
  PickPlaceBread: 240

hydra:
  run:
    dir: ${root}
