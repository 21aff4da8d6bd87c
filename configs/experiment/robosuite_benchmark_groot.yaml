# @package _global_
# The benchmark's policy with the GR00T N1.5-style DiT head (cross-attention to the MiniLM instruction
# tokens) instead of the MLP: the variant for machines with a GPU or many cores (grid=full uses it).
defaults:
  - robosuite_benchmark
  - override /model: groot_small
task_name: robosuite_benchmark_groot
trainer:
  max_epochs: 40
