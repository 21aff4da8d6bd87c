# Offline by default (runs land in <output_dir>/wandb, upload later with `wandb sync`).
# Online: logger.wandb.offline=false with WANDB_API_KEY set.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: vla
  name: ${task_name}
  save_dir: ${paths.output_dir}
  offline: true
  log_model: false
  group: ""
  tags: []
