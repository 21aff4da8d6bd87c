_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: cpu
devices: 1
max_epochs: 60
check_val_every_n_epoch: 1     # val loss each epoch; rollouts follow callbacks.rollout_eval.every_n_epochs
gradient_clip_val: 1.0
precision: 32-true
log_every_n_steps: 10
deterministic: false
num_sanity_val_steps: 0
enable_model_summary: false
