# Single VLM: cameras + instruction through PaliGemma's processor and language model; tokens are the
# hidden states of `select_layer` over the whole sequence (image and text mixed).
_target_: vla.models.encoders.EncoderConfig
kind: hf
hf_mode: vlm
model: google/paligemma-3b-pt-224
camera_keys: [image.agentview, image.wrist]
image_size: null          # fixed by the processor (and the number of image tokens)
select_layer: 12
dtype: bfloat16
