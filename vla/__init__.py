"""vla: VLA policies with a GR00T N1.5-style flow-matching head, and paired comparisons of
inference-time action-chunking strategies on robosuite."""

__version__ = "0.1.0"
