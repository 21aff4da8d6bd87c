"""Plain data that crosses module boundaries: what the data fixes, what an episode and a replan were, and
what an evaluation of one task found. Imports nothing from vla, so that reading records or writing a
report never pulls in models, envs or strategies."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class DataSpec:
    """Shapes the data fixes: per-key state dims and the env's action dim."""

    state_dims: dict[str, int]
    action_dim: int

    @property
    def state_dim(self) -> int:
        return sum(self.state_dims.values())


@dataclass
class EpisodeResult:
    task: str
    strategy: str
    episode: int
    seed: int
    success: bool
    length: int
    num_replans: int
    num_samples: int
    error: str | None = None  # an env worker that kept dying: no outcome, the pair is left out of every table
    perturbations: str = ""  # JSON list of what was perturbed (vla.envs.perturb events)


@dataclass
class ReplanRecord:
    """One row per replan, as the strategy contract lists (the chunk-size heatmap reads these)."""

    env: int
    episode: int
    inference: int
    step: int
    chunk_size: int
    num_samples: int
    ms: float
    extra: dict = field(default_factory=dict)


@dataclass
class TaskEvaluation:
    """Every strategy on one task, paired on the same initial states: the episodes, each strategy's
    replans, the per-strategy summary (`vla.eval.stats.summarize`) and the paired comparisons against the
    reference (`vla.eval.stats.paired_comparison`)."""

    task: str
    reference: str
    results: list[EpisodeResult]
    records: dict[str, list[ReplanRecord]]
    summary: dict[str, dict]
    comparisons: dict[str, dict]
