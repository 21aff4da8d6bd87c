# Evaluate a saved checkpoint: the same paired rollouts and artifacts as during training.
defaults:
  - rollout@_here_: default   # num_episodes, tasks, num_envs, seed, max_steps, caps, ... (configs/rollout/)
  - _self_
  - paths: default
  - env: lift_lowdim
  - strategy: [fixed, fixed_short, ema, bid, aac]
  - hydra: default

task_name: evaluate
ckpt_path: null          # path/to/last.ckpt: this, or `remote`
remote: null             # ws://host:port: a policy served elsewhere in mode sample (scripts/serve.py mode=sample, scripts/serve_lerobot.py)
remote_api_key_env: VLA_API_KEY   # the environment variable that holds the server's api_key, if it has one
remote_timeout_s: 30     # a request to the remote policy with no reply for this long fails the evaluation
allow_remote_code: false   # true lets a model folder's own Python run (transformers trust_remote_code): only on the command line, never from a file
name: default            # evaluations of the same name share a directory and resume there
output_dir: ${paths.log_dir}/evaluate/${name}
overwrite: false         # true: replace another run's results (metrics file, task folders) in output_dir
device: cpu              # where the policy runs (cuda on a GPU machine); the envs always run on the CPU
strategies: {}
weak_checkpoint: ${dirname:${ckpt_path}}/weak.ckpt   # BID's weak policy, next to the checkpoint (none for a remote policy)
metrics_file: metrics.json   # the scalar metrics, in output_dir (the benchmark names one per task)

hydra:
  run:
    dir: ${output_dir}
