# @package _global_
# One language-conditioned policy over five tasks (low-dim state, object state zero-padded to the widest),
# evaluated on each task with paired seeds. Groundwork for the benchmark: demo counts and training length
# are a first guess, not tuned.
defaults:
  - override /model: groot_small
task_name: multitask_lowdim
data:
  tasks: [Lift, Stack, PickPlaceCan, Door, NutAssemblyRound]
  dataset_path: ${paths.data_dir}/demos/{task}.hdf5
  num_demos: 50
model:
  policy:
    state_keys: [eef_pos, eef_quat, gripper_qpos, object_state]
    encoder:              # the instruction through the frozen, pretrained all-MiniLM-L6-v2
      kind: text
      max_text_tokens: 16
callbacks:
  rollout_eval:
    tasks: ${data.tasks}
    num_episodes: 20
