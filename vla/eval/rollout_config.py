"""How to roll out, said once (lerobot's `configs/default.py` `EvalConfig`): the episodes, envs, seeds, caps
and perturbation of an evaluation, shared by the training callback (`callbacks.rollout_eval`), the
evaluator, the runner, `scripts/evaluate.py` and the benchmark's jobs. configs/rollout/default.yaml holds
its fields; train's callback and evaluate compose it. Every field is checked in `__post_init__`, and an
error names its key.

The rollout cap is `max_steps` (every task) and `caps` (per task, over `max_steps`); `horizon` is the
chunk length only. A config that still says `horizon` for the cap, or `horizons`, is refused with the new
name (`vla.utils.config.refuse_renamed`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import InitVar, dataclass
from typing import Any

from vla.envs.config import EnvConfig, for_task
from vla.envs.libero_tasks import OFFICIAL_STATES_SEED
from vla.utils.config import CAP_MEANING, positive_int, refuse_renamed, to_plain

MAX_NUM_ENVS = 64  # envs stepped together: each is a simulator in memory (50 LIBERO envs took 21 GB)
# keys that were renamed: what each one is now, and what it means
RENAMED = {
    "horizon": ("max_steps", CAP_MEANING),
    "horizons": ("caps", "per-task rollout caps"),
}


def check_num_envs(num_envs: Any, key: str = "num_envs") -> int:
    """A whole number of envs in [1, MAX_NUM_ENVS], or a ValueError naming `key`, before any env exists."""
    positive_int(num_envs, key)
    if num_envs > MAX_NUM_ENVS:
        raise ValueError(
            f"{key}={num_envs} is more envs than one evaluation steps: at most {MAX_NUM_ENVS} "
            "(vla.eval.rollout_config.MAX_NUM_ENVS), each one a simulator in memory"
        )
    return num_envs


def _join(where: str, key: str) -> str:
    return key if where in ("", "evaluate") else f"{where}.{key}"


@dataclass
class RolloutConfig:
    """Paired, seeded rollouts: every strategy runs the same `num_episodes` seeds of each task."""

    num_episodes: int = 20
    tasks: list[str] | None = None  # the tasks evaluated; None: the env's task
    num_envs: int = 4  # envs stepped as one batch
    subprocess: bool = False  # true: one spawned worker process per env
    torch_threads: int | None = 1  # inference threads during rollouts (more only wait on a busy CPU)
    env_retries: int = 2  # re-runs of an episode whose env worker died, before it is an error
    timeout_s: float = 120.0  # an env worker that answers nothing for this long is dead
    seed: int = 0  # the initial states' seeds (-1: LIBERO's official init states)
    noise_seed: int = 0  # the policy's sampling noise; 0 = derived from the episode seed
    max_steps: int | None = None  # the rollout cap in control steps; None = the task's
    caps: dict[str, int] | None = None  # per-task rollout caps, over max_steps for the tasks they name
    perturbation: dict | None = None  # vla.envs.perturb.PerturbationConfig fields; None = nominal
    reference: str | None = None  # paired comparisons against this strategy; None = the first
    video_episodes: int = 0  # film the first episodes of each strategy
    video_camera: str = "agentview"  # the camera they are filmed from
    progress: bool = True  # a progress bar per (task, strategy)
    where: InitVar[str] = "rollout"  # the config key errors name

    def __post_init__(self, where: str) -> None:
        key = lambda name: _join(where, name)  # noqa: E731
        positive_int(self.num_episodes, key("num_episodes"))
        check_num_envs(self.num_envs, key("num_envs"))
        for name in ("subprocess", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{key(name)} must be true or false, got {getattr(self, name)!r}")
        if self.torch_threads is not None:
            positive_int(self.torch_threads, key("torch_threads"))
        positive_int(self.env_retries, key("env_retries"), minimum=0)
        if (
            isinstance(self.timeout_s, bool)
            or not isinstance(self.timeout_s, int | float)
            or self.timeout_s <= 0
        ):
            raise ValueError(f"{key('timeout_s')} must be a number of seconds > 0, got {self.timeout_s!r}")
        if self.seed != OFFICIAL_STATES_SEED:  # -1: LIBERO's official init states (vla.utils.seeding)
            positive_int(self.seed, key("seed"), minimum=0)
        positive_int(self.noise_seed, key("noise_seed"), minimum=0)
        if self.max_steps is not None:  # 0 is an error, never "unset"
            positive_int(self.max_steps, key("max_steps"))
        positive_int(self.video_episodes, key("video_episodes"), minimum=0)
        if self.video_episodes and not (isinstance(self.video_camera, str) and self.video_camera):
            raise ValueError(
                f"{key('video_camera')} must name a camera to film from, got {self.video_camera!r}"
            )
        if self.reference is not None and not isinstance(self.reference, str):
            raise ValueError(f"{key('reference')} must be a strategy's name or null, got {self.reference!r}")
        self.tasks = self._tasks(key("tasks"))
        self.caps = self._caps(key("caps"))
        self.perturbation = self._perturbation(key("perturbation"))

    def _tasks(self, key: str) -> list[str] | None:
        if not self.tasks:  # null or an empty list: the env's task
            return None
        if isinstance(self.tasks, str) or not all(isinstance(t, str) for t in self.tasks):
            raise ValueError(f"{key} must be a list of task names, got {self.tasks!r}")
        return list(self.tasks)

    def _caps(self, key: str) -> dict[str, int] | None:
        if not self.caps:
            return None
        if not isinstance(self.caps, Mapping):
            raise ValueError(f"{key} must map tasks to rollout caps, e.g. {{Lift: 120}}, got {self.caps!r}")
        for task, cap in self.caps.items():
            if self.tasks is not None and task not in self.tasks:
                raise ValueError(f"{key}.{task}: not among the evaluated tasks {self.tasks}")
            positive_int(cap, f"{key}.{task}")
        return dict(self.caps)

    def _perturbation(self, key: str) -> dict | None:
        if not self.perturbation:
            return None
        from vla.envs.perturb import PerturbationConfig
        from vla.utils.config import build_dataclass

        if isinstance(self.perturbation, PerturbationConfig):  # a field added since keys unset: as before
            fields = dataclasses.asdict(self.perturbation)
            return {k: v for k, v in fields.items() if k != "instruction_shift" or v}
        try:  # its fields and values, checked here
            build_dataclass(PerturbationConfig, self.perturbation, key)
        except ValueError as err:
            raise ValueError(str(err) if key in str(err) else f"{key}: {err}") from None
        return dict(self.perturbation)

    def env_configs(self, env: EnvConfig, where: str = "") -> list[EnvConfig]:
        """One env config per evaluated task (`env`'s task when `tasks` is null), each with its cap, and the
        video camera set when episodes are filmed; `where` prefixes the keys errors name."""
        base = env
        if self.max_steps is not None:  # a cap of its own, without touching the env used for demos
            base = dataclasses.replace(base, max_steps=self.max_steps)
        if self.video_episodes:  # film the first episodes of each strategy (renders only those frames)
            base = dataclasses.replace(base, video_camera=self.video_camera)
        tasks = self.tasks or [base.task]
        caps = self.caps or {}
        for task in caps:
            if task not in tasks:
                raise ValueError(f"{where}caps.{task}: not among the evaluated tasks {tasks}")
        return [
            dataclasses.replace(for_task(base, t, f"{where}tasks"), max_steps=caps.get(t, base.max_steps))
            for t in tasks
        ]

    def outcome(self) -> dict[str, Any]:
        """The fields that change what the episodes are, as evaluation keys hash them (under the names they
        had before this class, so that a key made then is the key of the same evaluation now). How many
        envs, processes, threads, retries, films and bars run them changes no episode."""
        return {
            "tasks": self.tasks,
            "perturbation": self.perturbation,
            "episodes": self.num_episodes,
            "seed": self.seed,
            "horizon": self.max_steps,
            "horizons": self.caps or {},
            "noise_seed": self.noise_seed,
        }


FIELDS = tuple(f.name for f in dataclasses.fields(RolloutConfig))


def rollout_config(value: Any = None, where: str = "rollout") -> RolloutConfig:
    """A RolloutConfig from a mapping (a Hydra node or a dict: its RolloutConfig keys; others are refused
    naming `where`), or one unchanged."""
    if isinstance(value, RolloutConfig):
        return value
    value = to_plain(value) if value is not None else {}
    if not isinstance(value, Mapping):
        raise ValueError(
            f"config '{where}' must be a mapping of RolloutConfig fields, got {type(value).__name__}"
        )
    refuse_renamed(list(value), RENAMED, where, _join)
    unknown = sorted(set(value) - set(FIELDS) - {"_target_"})
    if unknown:
        raise ValueError(
            f"config '{where}' has unknown key(s) {unknown}; RolloutConfig accepts {sorted(FIELDS)}"
        )
    return RolloutConfig(**{k: v for k, v in value.items() if k != "_target_"}, where=where)


def pick(node: Mapping, where: str) -> RolloutConfig:
    """The RolloutConfig of a config that holds its fields among others (evaluate's, the callback's)."""
    refuse_renamed(list(node), RENAMED, where, _join)
    return rollout_config({k: to_plain(node[k]) for k in FIELDS if k in node}, where)
