# How to roll out (vla.eval.rollout_config.RolloutConfig, checked there): composed into the training
# callback's node (configs/callbacks/rollout_eval.yaml) and into configs/evaluate.yaml, so both read the
# same keys. The rollout cap is max_steps / caps; `horizon` is the chunk length only.
num_episodes: 20
tasks: null              # a list of task names; null = env.task
num_envs: 4              # envs stepped as one batch
subprocess: false        # true: one spawned worker process per env
torch_threads: 1         # inference threads during rollouts (more only wait on a busy CPU)
env_retries: 2           # re-runs of an episode whose env worker died, before it is recorded as an error
timeout_s: 120.0         # an env worker that answers nothing for this long is dead
seed: 0                  # initial states (-1: LIBERO's official init states)
noise_seed: 0            # the policy's sampling noise; 0 = derived from the episode seed as in training
max_steps: null          # rollout cap in control steps; null = the task's
caps: null               # per-task caps, e.g. {Lift: 120, Stack: 250}; over max_steps for those tasks
perturbation: null       # vla.envs.perturb.PerturbationConfig fields, e.g. {displace_prob: 1.0} or {init_range_scale: 2.0}
reference: null          # paired comparisons (McNemar) against this strategy; null = the first
video_episodes: 0        # mp4 of the first episodes of each strategy (videos/<task>/)
video_camera: agentview
progress: true           # a progress bar per (task, strategy)
