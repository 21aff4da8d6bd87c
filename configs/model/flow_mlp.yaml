# A small flow-matching action-chunk policy on low-dimensional state (CPU-sized).
_target_: vla.lit_module.VLALitModule
policy:
  state_keys: [eef_pos, eef_quat, gripper_qpos, object_state]
  horizon: 16
  num_inference_steps: 4
  norm_mode: min_max
  head:
    kind: mlp
    hidden_dim: 512
    num_layers: 3
    time_dim: 64
    dropout: 0.0
seed: ${seed}
ema_decay: null          # e.g. 0.999: EMA of the weights for validation, rollouts and load_policy
optimizer:               # torch.optim.AdamW(params, ...): GR00T's fine-tuning recipe
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-3
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
scheduler:               # linear warmup, then cosine decay, stepped every batch
  _target_: vla.lit_module.warmup_cosine_schedule
  _partial_: true
  warmup_ratio: 0.05
  min_lr_ratio: 0.0
