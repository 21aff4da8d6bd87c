"""Policy building blocks: flow matching, normalization, velocity networks."""
