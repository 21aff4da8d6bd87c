# The GR00T N1.5 action head at CPU size: DiT with adaLN, alternating cross/self attention.
_target_: vla.lit_module.VLALitModule
policy:
  state_keys: [eef_pos, eef_quat, gripper_qpos, object_state]
  horizon: 16
  num_inference_steps: 4
  norm_mode: min_max
  head:
    kind: groot
    hidden_dim: 128
    num_layers: 4
    num_heads: 4
    dropout: 0.0
    output_dim: 128
    encoder_hidden_dim: 128
    vl_adapter_layers: 1
    vl_adapter_heads: 4
    num_future_tokens: 8
    max_state_dim: 64
    max_action_dim: 32
    num_embodiments: 1
    vl_position_embedding: false   # true: a learned embedding per VL token (CNN tokens carry no position)
seed: ${seed}
ema_decay: null          # e.g. 0.999: EMA of the weights for validation, rollouts and load_policy
optimizer:               # torch.optim.AdamW(params, ...): GR00T's fine-tuning recipe
  _target_: torch.optim.AdamW
  _partial_: true
  lr: 3.0e-4
  weight_decay: 1.0e-5
  betas: [0.95, 0.999]
scheduler:               # linear warmup, then cosine decay, stepped every batch
  _target_: vla.lit_module.warmup_cosine_schedule
  _partial_: true
  warmup_ratio: 0.05
  min_lr_ratio: 0.0
