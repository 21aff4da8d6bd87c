# A LIBERO task (vla.envs.libero) under the AAC authors' protocol: official init states for the main set
# (negative episode seeds), 10 settle steps, the suite's cap (220 spatial, 280 object, 300 goal, 520 libero_10,
# the settle steps included), success = LIBERO's done.
_target_: vla.envs.EnvConfig
kind: libero             # vla.envs.config.LiberoConfig: env.task must be one of its tasks
task: libero_spatial-0   # <suite>-<index>: libero_spatial, libero_object, libero_goal, libero_10; 0..9
robot: Panda
controller: BASIC        # unused: LIBERO builds its own OSC_POSE controller
max_steps: null          # the rollout cap; null = the suite's
cameras: []              # agentview and robot0_eye_in_hand for pixel policies
image_size: 128
use_object_obs: true
