# GR00T N1.5-like: an Eagle-style VLM (SigLIP vision + Qwen LLM), hidden states of LLM layer 12.
# Eagle 2.5 needs trust_remote_code and a local copy of its code and weights; any other VLM with a
# processor (SmolVLM, PaliGemma, ...) works the same way.
_target_: vla.models.encoders.EncoderConfig
kind: hf
hf_mode: vlm
model: checkpoints/eagle_vlm  # placeholder: a local folder holding the Eagle config, code and weights
trust_remote_code: true
camera_keys: [image.agentview, image.wrist]
image_size: null
select_layer: 12
dtype: bfloat16
