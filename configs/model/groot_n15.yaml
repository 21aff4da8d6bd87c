# GR00T N1.5's released head dimensions (for GPUs): width 1536 = 32 heads x 48, 16 layers, horizon 16.
_target_: vla.lit_module.VLALitModule
policy:
  state_keys: [eef_pos, eef_quat, gripper_qpos, object_state]
  horizon: 16
  num_inference_steps: 4
  head:
    kind: groot
    hidden_dim: 1536
    num_layers: 16
    num_heads: 32
    dropout: 0.2
    output_dim: 1024
    encoder_hidden_dim: 1024
    vl_adapter_layers: 4
    vl_adapter_heads: 32
    num_future_tokens: 32
    max_state_dim: 64
    max_action_dim: 32
    num_embodiments: 32
seed: ${seed}
ema_decay: null          # e.g. 0.999: EMA of the weights for validation, rollouts and load_policy
optimizer:               # torch.optim.AdamW(params, ...): GR00T's fine-tuning recipe
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 1.0e-4
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
scheduler:               # linear warmup, then cosine decay, stepped every batch
  _target_: vla.lit_module.warmup_cosine_schedule
  _partial_: true
  warmup_ratio: 0.05
  min_lr_ratio: 0.0
