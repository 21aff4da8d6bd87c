# Why AAC's action entropy falls along the chunk, by experiment (issue #13, item 1): the benchmark's own
# policy for `task` beside policies trained by the same recipe with one candidate cause changed, all probed
# on the same demonstration states at several flow-step counts (vla.eval.entropy_probe).
#   python scripts/entropy_study.py                        # Lift: trains the variants (resumable), probes
#   python scripts/entropy_study.py task=Door checkpoint=epoch_039.ckpt variants=null   # the policy alone ({} would merge, not clear)
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: entropy_study
task: Lift
experiment: robosuite_benchmark_single      # the benchmark's recipe (configs/experiment/)
checkpoint: epoch_029.ckpt                  # which of each run's checkpoints is probed (the pilot's choice)
benchmark_root: ${paths.log_dir}/benchmark/paper_regime
baseline: ${benchmark_root}/train/${task}/seed0/checkpoints/${checkpoint}
variants:                                   # name -> scripts/train.py overrides: one candidate cause each
  iid_noise_off: [data.collect.noise.action_std=0]
  smooth_path: [data.collect.noise.action_std=0, data.collect.noise.path_std=0.02]
  no_pause_one_speed: ["data.collect.noise.pause_range=[0,0]", "data.collect.noise.speed_range=[1.0,1.0]"]
  dit_head: [model=groot_small]
dataset: ${paths.data_dir}/demos/${task}.hdf5   # the demonstrations whose states are probed
num_states: 256
num_samples: 20
flow_steps: [1, 4, 16]
seed: 0
root: ${paths.log_dir}/entropy_study/${task}
out_dir: ${root}/report
progress: true

hydra:
  run:
    dir: ${root}
