# Random-weight tiny encoder (NOT pretrained): tests and CPU demos only.
_target_: vla.models.encoders.EncoderConfig
kind: tiny
camera_keys: [image.agentview, image.wrist]
image_size: 32
patch_size: 8
tiny_dim: 32
tiny_layers: 2
dropout: 0.1
max_text_tokens: 32
select_layer: null
dtype: float32
seed: 0
