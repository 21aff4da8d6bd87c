"""Inference-time chunking: pure tensor kernels (aac, bid, ensemble) and rollout strategies."""
