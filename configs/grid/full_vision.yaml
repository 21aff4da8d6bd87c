# @package _global_
# The full grid with the vision policy (GPU): proprioception and two cameras, no object state.
defaults:
  - full
  - _self_
grid_name: full_vision
experiment: robosuite_benchmark_vision
eval_overrides: [env=robosuite_vision, device=cuda]
