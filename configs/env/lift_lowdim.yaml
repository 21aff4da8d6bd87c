# robosuite Lift, low-dimensional observations (no cameras: no rendering cost).
_target_: vla.envs.EnvConfig
kind: robosuite          # vla.envs.config.RobosuiteConfig: env.task must be one of its tasks
task: Lift
robot: Panda
controller: BASIC
max_steps: null          # the rollout cap; null = the task's (Lift: 200 steps at 20 Hz)
cameras: []
image_size: 84
use_object_obs: true
