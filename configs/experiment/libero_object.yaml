# @package _global_
# One language-conditioned policy for the 10 tasks of libero_object, as the paper trains one per suite:
# the frozen, pretrained MiniLM instruction tokens plus low-dim state (proprioception, and every object and
# fixture of the suite's scenes in one fixed layout: vla.envs.libero_scene; nothing in it names the task,
# so the instruction alone says what to do), the MLP flow head. 50 scripted demonstrations per
# task (LIBERO's count), collected from sampled placements, never the official init states.
defaults:
  - override /env: libero
  - override /model: flow_mlp
  - override /strategy: [fixed]   # training rollouts pick the checkpoint at h = 16; grid=libero compares
task_name: libero_object
env:
  task: libero_object-0
data:
  tasks: [libero_object-0, libero_object-1, libero_object-2, libero_object-3, libero_object-4, libero_object-5, libero_object-6, libero_object-7, libero_object-8, libero_object-9]
  dataset_path: ${paths.data_dir}/demos/{task}.hdf5
  num_demos: 50
  batch_size: 256
model:
  policy:
    state_keys: [eef_pos, eef_axisangle, gripper_qpos, object_state]
    encoder:              # the instruction through the frozen, pretrained all-MiniLM-L6-v2
      kind: text
      max_text_tokens: 24
trainer:
  max_epochs: 60
callbacks:
  model_checkpoint:       # every 20 epochs a checkpoint to choose from on pilot states (grid=libero)
    filename: "epoch_{epoch:03d}"
    save_top_k: -1
    every_n_epochs: 20
    monitor: null
  rollout_eval:
    tasks: ${data.tasks}
    num_episodes: 10      # sampled placements (non-negative seeds): the official states stay held out
    every_n_epochs: 20
    num_envs: 5
    video_episodes: 0     # filming renders a camera every step (~5 steps/s here): ask for it when wanted
