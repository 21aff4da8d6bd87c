# Collect scripted-expert demos (robomimic HDF5): `python scripts/collect_demos.py [overrides]`.
#   env=<option> num_demos=100 workers=2           one task (env.task), one file
#   tasks=[Lift,Stack] num_demos=50                several tasks, one file each (out_path per task)
# Collection is resumable: rerunning with the same settings reuses `<out_path>.parts/`.
defaults:
  - env: lift_lowdim
  - paths: default
  - hydra: default
  - _self_

task_name: collect
num_demos: 50
workers: 1               # spawned worker processes, one env each
seed: 0
tasks: null              # list of task names; null = [env.task]
out_path: ${paths.data_dir}/demos/${env.task}.hdf5   # resolved per task
max_attempts_factor: 2.0 # give up after num_demos * this many attempts
progress: true
mix_versions: false      # true: resume from shards of other expert/env code or settings (each one named)
noise:                   # ExpertNoise: how varied the demonstrations are (all zeros: deterministic)
  action_std: 0.05
  speed_range: [0.5, 1.0]
  pause_range: [0, 6]
  waypoint_jitter: 0.01
