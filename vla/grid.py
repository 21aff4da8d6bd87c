"""The benchmark grid as typed, validated data (configs/grid/<name>.yaml composed into configs/benchmark.yaml):
its parts, the policies and the tasks they serve, caps, choices. vla.benchmark plans and runs it."""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

from vla.protocol import INITIAL_STATES, block_seed

# grid.json keeps the names its keys were recorded with: the report, the registrations and the protocol's
# checks read them as written, so the caps are `horizons` there. A grid config says `caps`; the old name
# is refused there, and mapped when a record is read back (`from_record`).
RECORDED_NAMES = {"caps": "horizons"}


def _renamed(grid: dict, names: dict[str, str]) -> dict:
    """`grid` and its parts with the keys in `names` renamed, every key in its place."""
    out = {names.get(k, k): v for k, v in grid.items()}
    if isinstance(out.get("parts"), dict):
        out["parts"] = {
            n: {names.get(k, k): v for k, v in p.items()} if isinstance(p, dict) else p
            for n, p in out["parts"].items()
        }
    return out


def as_recorded(grid: dict) -> dict:
    """A grid's fields (`dataclasses.asdict(BenchmarkConfig)`) under the names grid.json records."""
    return _renamed(grid, RECORDED_NAMES)


def from_record(grid: dict) -> dict:
    """A recorded grid.json's keys under the names BenchmarkConfig takes now."""
    return _renamed(grid, {v: k for k, v in RECORDED_NAMES.items()})


def refuse_recorded_names(cfg) -> None:
    """`horizons` in a grid config (the grid's or a part's) is refused naming `caps`."""
    if cfg.get("horizons") is not None:
        raise ValueError("benchmark: 'horizons' is now 'caps' (per-task rollout caps)")
    for name, part in (cfg.get("parts") or {}).items():
        if part is not None and "horizons" in part:
            raise ValueError(
                f"benchmark: 'parts.{name}.horizons' is now 'parts.{name}.caps' (its rollout caps)"
            )


@dataclass
class GridPart:
    """One evaluated slice of the grid: these strategy config groups on these tasks and conditions."""

    strategies: list[str]  # configs/strategy/<name>.yaml groups
    tasks: list[str]
    conditions: list[str]  # keys of BenchmarkConfig.conditions
    train_seeds: list[int]
    noise_seeds: list[int]
    episodes: int  # per (task, strategy, training seed, noise seed) block
    seed_set: str | None = None  # pilot | main | confirm (vla.protocol.SEED_ROOTS); None: the legacy seeds
    # a checkpoint file name (e.g. epoch_019.ckpt) this part evaluates instead of the chosen one: the pilot's
    # checkpoint sweep, one part per checkpoint, read by vla.protocol.pilot_choices
    checkpoint: str | None = None
    # per-task rollout caps of this part, over the grid's `caps` (the pilot runs with generous caps;
    # the main run's are then set from the pilot's successes, vla.protocol.check_caps)
    caps: dict[str, int] | None = None
    # sampled: initial states from the part's seed set; official: a LIBERO task's official init states
    # (0..episodes-1, the same for every block: the paper's main protocol)
    initial_states: str = INITIAL_STATES[0]

    def __post_init__(self) -> None:
        if self.initial_states not in INITIAL_STATES:
            raise ValueError(
                f"benchmark grid: initial_states must be sampled or official, got {self.initial_states!r}"
            )
        if self.initial_states == "official":
            from vla.envs.libero_tasks import NUM_OFFICIAL_STATES, is_libero

            others = [t for t in self.tasks if not is_libero(t)]
            if others or self.episodes > NUM_OFFICIAL_STATES:
                raise ValueError(
                    f"benchmark grid: initial_states official needs LIBERO tasks (not {others}) and at most "
                    f"{NUM_OFFICIAL_STATES} episodes (got {self.episodes})"
                )
        for name in ("strategies", "tasks", "conditions", "train_seeds", "noise_seeds"):
            if not getattr(self, name):
                raise ValueError(f"benchmark grid: `{name}` must list at least one entry")
        if self.episodes < 1:
            raise ValueError(f"benchmark grid: episodes must be >= 1, got {self.episodes}")
        if self.seed_set is not None:
            block_seed(self.seed_set, 0, 0)  # a clear error for an unknown set


@dataclass
class BenchmarkConfig:
    root: str
    experiment: str  # configs/experiment/<name>.yaml: the policy
    parts: dict[str, GridPart]  # name -> a slice of the grid; evaluated under <root>/<name>/
    conditions: dict[str, dict | None]  # name -> vla.envs.perturb.PerturbationConfig fields (None: nominal)
    caps: dict[str, int] = field(default_factory=dict)  # per-task rollout caps
    train_overrides: list[str] = field(default_factory=list)
    eval_overrides: list[str] = field(default_factory=list)
    jobs: int = 2  # subprocesses at once (an evaluation on one torch thread, a training on cores / jobs)
    num_envs: int = 4  # envs batched in one evaluation process
    ablation_groups: list[str] = field(default_factory=lambda: ["aac_ablation"])  # tabled apart in the report
    # the registered primary tests, {name, comparison, test}, and the values chosen on pilot states
    primary: list[dict] = field(default_factory=list)
    # what the primary tests treat as independent (vla.report.hypotheses): `task` (the protocol's: a
    # claim across tasks) or `pair` (pairs within cells; the default, as the grids registered before it)
    unit_of_inference: str = "pair"
    choices: dict = field(default_factory=dict)  # best fixed h per task, checkpoints per task, alpha
    registration: str | None = None  # docs/preregistration.md: the main parts must match it
    # one policy per task: {task: its scripts/train.py overrides}, each trained with env.task=<task> under
    # train/<task>/seed<T>/ and evaluated on that task only; empty: one `experiment` policy for every task
    policies: dict[str, list[str]] = field(default_factory=dict)
    # policies that serve several tasks (one per LIBERO suite): {policy: its tasks}. Such a policy trains
    # once per seed under train/<policy>/seed<T>/ without env.task, its tasks are evaluated together, and an
    # `experiment=<name>` among its overrides replaces the grid's experiment. A policy not named here
    # serves the task of its own name
    policy_tasks: dict[str, list[str]] = field(default_factory=dict)
    # the pilot's checkpoint choice: the highest success at h = 16 within this band (vla.protocol); the
    # robosuite grids keep the base policy where a paired difference carries information, LIBERO takes the best
    checkpoint_band: tuple[float, float] = (0.5, 0.9)
    # true: the caps are the task's own (LIBERO's suite caps, the authors' client), not fitted to the pilot;
    # registering reports the pilot's lengths against them instead of refusing
    fixed_caps: bool = False
    # local: subprocesses here, `jobs` at a time; slurm: one SLURM job per grid job through submitit
    launcher: str = "local"
    slurm: dict = field(default_factory=dict)  # submitit executor parameters, e.g. {timeout_min: 240}
    reference_grid: str | None = "full"  # configs/grid/<name>.yaml that the report's grid table compares with
    # a published table to set beside ours, per policy group: {source, note, rates: {policy: {arm: %}},
    # average: {arm: %}} (arms fixed_h<N> and aac; the report's suite table, vla.report.suites)
    published: dict = field(default_factory=dict)
    # where grid.json and invocations.json go (default: root). A grid on another grid's root (its policies
    # and pilot records) keeps them apart, so that neither overwrites the other's registration or wall time
    meta_dir: str | None = None
    # train: the grid trains its policies; remote: every evaluation drives a policy served elsewhere (issue
    # #42): `remote` names each policy's websocket address ({policy: ws://...}, `all` for the one shared
    # policy). No training then, one training seed (the served policy), no checkpoint sweep
    policy_source: str = "train"
    remote: dict[str, str] = field(default_factory=dict)

    @property
    def meta(self) -> Path:
        return Path(self.meta_dir or self.root)

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("benchmark: `parts` must name at least one slice of the grid")
        self.parts = {
            name: part if isinstance(part, GridPart) else GridPart(**part)
            for name, part in self.parts.items()
        }
        for name, part in self.parts.items():
            if name in ("train", "logs", "grids"):
                raise ValueError(f"benchmark parts.{name}: the name is reserved for {name}/ under root")
            unknown = [c for c in part.conditions if c not in self.conditions]
            if unknown:
                raise ValueError(
                    f"benchmark parts.{name}.conditions: {unknown} not among conditions {list(self.conditions)}"
                )
        owner: dict[tuple, str] = {}
        for name, part in self.parts.items():  # a block evaluated twice would be counted twice
            for cell in itertools.product(
                part.conditions,
                part.tasks,
                part.train_seeds,
                part.noise_seeds,
                part.strategies,
                [part.seed_set],
                [part.checkpoint],
            ):
                if cell in owner:
                    raise ValueError(
                        f"benchmark parts.{name} and parts.{owner[cell]} both evaluate (condition, task, "
                        f"training seed, noise seed, strategies, seed set, checkpoint) = {cell}"
                    )
                owner[cell] = name
        strays = sorted(set(self.policy_tasks) - set(self.policies))
        if strays:
            raise ValueError(
                f"benchmark policy_tasks: {strays} are not among the policies {list(self.policies)}"
            )
        served = [t for tasks in self.policy_tasks.values() for t in tasks]
        twice = sorted({t for t in served if served.count(t) > 1})
        if twice:
            raise ValueError(f"benchmark policy_tasks: tasks {twice} are served by more than one policy")
        missing = sorted({t for p in self.parts.values() for t in p.tasks if self.policy_of(t) is None})
        if self.policies and missing:
            raise ValueError(f"benchmark policies: tasks {missing} are evaluated but have no policy")
        low, high = self.checkpoint_band
        if not 0.0 <= low <= high <= 1.0:
            raise ValueError(
                f"benchmark checkpoint_band must be 0 <= low <= high <= 1, got {self.checkpoint_band}"
            )
        self.check_published()
        from vla.report.hypotheses import UNITS, check_primary_cells

        for spec in self.primary:
            check_primary_cells(spec)
        if self.unit_of_inference not in UNITS:
            raise ValueError(
                f"benchmark unit_of_inference must be one of {list(UNITS)}, got {self.unit_of_inference!r}"
            )
        if self.launcher not in ("local", "slurm"):
            raise ValueError(f"benchmark launcher must be 'local' or 'slurm', got {self.launcher!r}")
        if self.jobs < 1 or self.num_envs < 1:
            raise ValueError(f"benchmark jobs and num_envs must be >= 1, got {self.jobs} and {self.num_envs}")
        self.check_remote()

    def check_remote(self) -> None:
        """policy_source=remote: an address for every policy, one training seed, no checkpoint sweep."""
        if self.policy_source not in ("train", "remote"):
            raise ValueError(
                f"benchmark policy_source must be 'train' or 'remote', got {self.policy_source!r}"
            )
        if self.policy_source == "train":
            if self.remote:
                raise ValueError("benchmark remote: addresses given, but policy_source is 'train'")
            return
        wanted = list(self.policies) or ["all"]
        missing = [p for p in wanted if not str(self.remote.get(p, "")).startswith(("ws://", "wss://"))]
        if missing:
            raise ValueError(
                f"benchmark remote: policy_source=remote needs a ws:// or wss:// address for {missing} "
                f"(remote={self.remote}; `all` names the grid's one shared policy)"
            )
        if len(self.train_seeds) != 1:
            raise ValueError(
                f"benchmark policy_source=remote: the parts name training seeds {self.train_seeds}, but a "
                "served policy is one policy: give every part one training seed"
            )
        swept = [name for name, part in self.parts.items() if part.checkpoint]
        if swept:
            raise ValueError(
                f"benchmark parts {swept} sweep checkpoints, which a served policy does not have"
            )

    def remote_of(self, policy: str | None) -> str | None:
        """The address of the served policy that `policy` names (None: the grid trains its policies)."""
        if self.policy_source != "remote":
            return None
        return self.remote[policy or "all"]

    def check_published(self) -> None:
        """`published`: a source, and per policy group {fixed_h<N> | aac: a percentage}."""
        if not self.published:
            return
        if not isinstance(self.published.get("source"), str):
            raise ValueError("benchmark published.source: name where the published numbers come from")
        rates_by_group = self.published.get("rates") or {}
        if not isinstance(rates_by_group, dict):
            raise ValueError(
                f"benchmark published.rates: expected {{group: {{arm: %}}}}, got {rates_by_group!r}"
            )
        for group, rates in rates_by_group.items():
            where = f"benchmark published.rates.{group}"
            if group not in self.policy_tasks:
                raise ValueError(f"{where}: not among the policy groups {list(self.policy_tasks)}")
            if not isinstance(rates, dict):
                raise ValueError(f"{where}: expected {{arm: %}}, got {rates!r}")
            arms = [k for k in rates if not re.fullmatch(r"fixed_h\d+|aac", str(k))]
            if arms:
                raise ValueError(f"{where}: arms {arms} are not fixed_h<N> or aac")
            bad = {
                k: v
                for k, v in rates.items()
                if isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v <= 100
            }
            if bad:
                raise ValueError(f"{where}: rates must be percentages (0-100), got {bad}")
            if rates and all(v <= 1 for v in rates.values()):
                raise ValueError(f"{where}: every rate is at most 1, a fraction? Give percentages: {rates}")

    def experiment_of(self, policy: str | None) -> str:
        """The experiment a policy trains: the last `experiment=` among its overrides, else the grid's."""
        named = [a.partition("=")[2] for a in self.policies.get(policy, []) if a.startswith("experiment=")]
        return named[-1] if named else self.experiment

    def policy_of(self, task: str) -> str | None:
        """The policy that serves `task` (None: the grid's one shared policy, or no policy serves it)."""
        for policy, tasks in self.policy_tasks.items():
            if task in tasks:
                return policy
        return task if task in self.policies else None

    def policy_groups(self, tasks: list[str]) -> list[tuple[str | None, list[str]]]:
        """`tasks` split by the policy that serves them, in order: one evaluation each."""
        if not self.policies:
            return [(None, list(tasks))]
        groups: dict[str | None, list[str]] = {}
        for task in tasks:
            groups.setdefault(self.policy_of(task), []).append(task)
        return list(groups.items())

    @property
    def train_seeds(self) -> list[int]:
        return sorted({s for part in self.parts.values() for s in part.train_seeds})


def benchmark_config(cfg) -> BenchmarkConfig:
    """The typed grid from a composed configs/benchmark.yaml (only its grid keys are resolved)."""
    from omegaconf import OmegaConf

    from vla.utils.config import build_dataclass

    refuse_recorded_names(cfg)
    keys = ("root", "experiment", "parts", "conditions", "caps", "train_overrides", "eval_overrides")
    keys += ("reference_grid",)
    optional = ("primary", "choices", "registration", "launcher", "slurm", "policies", "meta_dir")
    optional += ("policy_tasks", "checkpoint_band", "fixed_caps", "published", "unit_of_inference")
    optional += ("policy_source", "remote")
    plain = {
        k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k]
        for k in (*keys, *(k for k in optional if cfg.get(k) is not None))
    }
    return build_dataclass(
        BenchmarkConfig, {**plain, "jobs": cfg.jobs, "num_envs": cfg.num_envs}, "benchmark"
    )
