# SigLIP dual tower: per camera the vision tower's last hidden state, then the text tower's tokens.
# `model` is a hub id or a local folder written by save_pretrained; offline, use a local folder.
_target_: vla.models.encoders.EncoderConfig
kind: hf
hf_mode: dual
model: google/siglip-base-patch16-224
camera_keys: [image.agentview, image.wrist]
image_size: null          # null = the processor's size (224)
max_text_tokens: 64       # SigLIP's text tower was trained on 64 padded tokens
select_layer: null
dtype: bfloat16
