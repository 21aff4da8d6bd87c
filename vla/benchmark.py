"""The benchmark grid behind scripts/benchmark.py: train one policy per training seed, then evaluate every
checkpoint under every condition and policy noise seed, paired across strategies, and write the report.

Each unit of work is a `scripts/train.py` or `scripts/evaluate.py` subprocess with its own log, run `jobs`
at a time. The grid is resumable at every level: a finished job leaves a marker and is skipped, an
interrupted training resumes from its last.ckpt, an interrupted evaluation from its saved (task, strategy)
parts. Layout under `root`:

    train/seed<T>/checkpoints/last.ckpt
    <part>/<condition>/seed<T>/noise<N>/<task>/episodes.csv, records.csv   (one dir per grid part)
    logs/<job>.log

Within one (training seed, noise seed) block, every strategy meets the same initial states; blocks draw
different initial states (`eval_seed`), so all pairs of a cell are independent.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
from pathlib import Path

from vla.envs.libero_tasks import OFFICIAL_STATES_SEED
from vla.grid import BenchmarkConfig, GridPart, as_recorded, benchmark_config  # noqa: F401 (re-exported)
from vla.protocol import block_seed
from vla.registration import deviations, read_registration
from vla.scheduler import Job, make_executor, run_jobs
from vla.utils.fingerprint import portable_path
from vla.utils.io import atomic_path

ROOT = Path(__file__).resolve().parents[1]  # the repository: scripts/ and configs/


def eval_seed(train_seed: int, noise_seed: int, seed_set: str | None = None) -> int:
    """The initial-state seed of a (training seed, noise seed) block: distinct blocks, distinct states, and
    disjoint pilot / main / confirmatory sets (`vla.protocol.block_seed`). No set: the seeds of the grids
    run before seed sets existed."""
    if seed_set is not None:
        return block_seed(seed_set, train_seed, noise_seed)
    return 1000 * (train_seed + 1) + noise_seed


def checkpoint_dir(root: Path, train_seed: int, policy: str | None = None) -> Path:
    return root / "train" / (f"{policy}/seed{train_seed}" if policy else f"seed{train_seed}")


def _training_jobs(
    cfg: BenchmarkConfig, python: str, needed: set[tuple[str, int]] | None = None
) -> list[Job]:
    """One training per seed (a shared policy) or per (policy, seed) (`policies`); only those that serve a
    (task, training seed) in `needed`, when given: a policy or a seed no selected part evaluates is not
    trained."""
    root, jobs = Path(cfg.root), []
    wanted = None if needed is None else {(cfg.policy_of(t), s) for t, s in needed}
    policies = cfg.policies.items() if cfg.policies else [(None, [])]
    for policy, extra in policies:
        experiment = cfg.experiment_of(policy)
        extra = [a for a in extra if not a.startswith("experiment=")]
        single_task = policy is not None and policy not in cfg.policy_tasks
        for seed in cfg.train_seeds:
            if wanted is not None and (policy, seed) not in wanted:
                continue
            out = checkpoint_dir(root, seed, policy)
            argv = [python, str(ROOT / "scripts/train.py"), f"experiment={experiment}", f"seed={seed}"]
            argv += [f"hydra.run.dir={out}", *([f"env.task={policy}"] if single_task else [])]
            argv += cfg.train_overrides
            name = f"train_{policy}_seed{seed}" if policy else f"train_seed{seed}"
            jobs.append(Job(name, [*argv, *extra], out / "done.json", root=root))
    return jobs


def block_checkpoint(cfg: BenchmarkConfig, seed: int, task: str | None, part: GridPart | None = None) -> Path:
    """The checkpoint a block on `task` evaluates: the part's own (a checkpoint sweep), the pilot-chosen one
    (choices.checkpoints[task]) or last.ckpt, of the policy that serves the task."""
    chosen = (cfg.choices.get("checkpoints") or {}).get(task) if task else None
    name = (part.checkpoint if part else None) or chosen or "last.ckpt"
    return checkpoint_dir(Path(cfg.root), seed, cfg.policy_of(task) if task else None) / "checkpoints" / name


def group_strategies(group: str) -> dict[str, dict]:
    """The strategies a configs/strategy/<group>.yaml defines: {name: its config node}."""
    from omegaconf import OmegaConf

    path = ROOT / "configs" / "strategy" / f"{group}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"benchmark: strategy group {group!r} has no {path}")
    return OmegaConf.to_container(OmegaConf.load(path)).get("strategies", {})


def chosen_params(cfg: BenchmarkConfig, groups: list[str]) -> dict[str, dict]:
    """choices.strategy_params for the strategies these groups define: the values chosen on pilot states
    (e.g. aac_pilot's alpha and execute) that override the group's defaults."""
    params = cfg.choices.get("strategy_params") or {}
    names = {n for g in groups for n in group_strategies(g)}
    return {name: values for name, values in params.items() if name in names}


def _hydra_value(value) -> str:
    """A Python value as a Hydra override value (dicts and lists in Hydra's grammar)."""
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "{" + ",".join(f"{k}:{_hydra_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    return str(value)


def plan(cfg: BenchmarkConfig, python: str = sys.executable, only: list[str] | None = None) -> list[Job]:
    """Every job of the grid, trainings first, then the parts' evaluations in their config order (of the
    parts in `only`, when given). With one policy per task, a block's tasks are separate evaluations,
    each with its own done marker."""
    root = Path(cfg.root)
    unknown = sorted(set(only or []) - set(cfg.parts))
    if unknown:
        raise ValueError(f"benchmark only={unknown}: not among the grid's parts {list(cfg.parts)}")
    needed = {
        (t, s)
        for kind, part in cfg.parts.items()
        if not only or kind in only
        for t in part.tasks
        for s in part.train_seeds
    }
    jobs = _training_jobs(cfg, python, needed) if cfg.policy_source == "train" else []
    for kind, part in cfg.parts.items():
        if only and kind not in only:
            continue
        for condition, seed, noise, (policy, tasks) in itertools.product(
            part.conditions, part.train_seeds, part.noise_seeds, cfg.policy_groups(part.tasks)
        ):
            out = root / kind / condition / f"seed{seed}" / f"noise{noise}"
            ckpt = block_checkpoint(cfg, seed, tasks[0] if policy else None, part)
            address = cfg.remote_of(policy)
            argv = [
                python,
                str(ROOT / "scripts/evaluate.py"),
                f"remote={address}" if address else f"ckpt_path={ckpt}",
                f"output_dir={out}",
                f"strategy={_hydra_value(part.strategies)}",
                f"tasks={_hydra_value(tasks)}",
                f"num_episodes={part.episodes}",
                f"seed={OFFICIAL_STATES_SEED if part.initial_states == 'official' else eval_seed(seed, noise, part.seed_set)}",
                f"noise_seed={noise}",
                f"num_envs={cfg.num_envs}",
                f"perturbation={_hydra_value(cfg.conditions[condition])}",
                "torch_threads=1",
                "progress=false",
            ]
            caps = {t: h for t, h in {**cfg.caps, **(part.caps or {})}.items() if t in tasks}
            if caps:
                argv.append(f"caps={_hydra_value(caps)}")
            for name, values in chosen_params(cfg, part.strategies).items():
                argv += [f"strategies.{name}.{k}={_hydra_value(v)}" for k, v in values.items()]
            argv += cfg.eval_overrides
            name, metrics, after = (
                f"{kind}_{condition}_seed{seed}_noise{noise}",
                "metrics.json",
                f"train_seed{seed}",
            )
            if policy:
                name, metrics, after = (
                    f"{name}_{policy}",
                    f"metrics_{policy}.json",
                    f"train_{policy}_seed{seed}",
                )
                argv.append(f"metrics_file={metrics}")
            trained = [] if address else [after]  # a served policy: no training to wait for, no file to read
            jobs.append(
                Job(name, argv, out / metrics, after=trained, inputs=[ckpt] * bool(trained), root=root)
            )
    return jobs


def _experiment_model(experiment: str) -> str | None:
    """The model config group an experiment selects (`override /model: <name>`), through its parents."""
    from omegaconf import OmegaConf

    path = ROOT / "configs" / "experiment" / f"{experiment}.yaml"
    if not path.exists():
        return None
    node = OmegaConf.to_container(OmegaConf.load(path))
    model = None
    for entry in node.get("defaults") or []:
        if isinstance(entry, str) and entry != "_self_":
            model = _experiment_model(entry) or model
        elif isinstance(entry, dict):
            model = entry.get("override /model", model)
    return model


def policy_heads(cfg: BenchmarkConfig) -> dict[str, str | None]:
    """The head each task's policy trains with ({task: kind}, or {"all": kind} for one shared policy): its
    last `model.policy.head.kind=` or `model=` override, else its experiment's model config."""
    from omegaconf import OmegaConf

    out = {}
    for policy, extra in (cfg.policies or {"all": []}).items():
        kind, model = None, _experiment_model(cfg.experiment_of(policy))
        for arg in [*cfg.train_overrides, *extra]:
            key, _, value = arg.partition("=")
            if key.lstrip("+") == "model":
                model = value
            elif key.lstrip("+") == "model.policy.head.kind":
                kind = value
        path = ROOT / "configs" / "model" / f"{model}.yaml"
        if kind is None and path.exists():
            kind = str(OmegaConf.select(OmegaConf.load(path), "policy.head.kind", default="mlp"))
        for task in cfg.policy_tasks.get(policy, [policy]):
            out[task] = kind  # None: an experiment this checkout does not have
    return out


def describe_grid(cfg: BenchmarkConfig) -> dict:
    """What the report needs to know beyond the records, read from the configs now: every strategy's kind
    and parameters with its group and role (main or ablation), and the reference grid's parts."""
    from omegaconf import OmegaConf

    from vla.inference.base import describe_strategy_config

    strategies = {}
    params = cfg.choices.get("strategy_params") or {}
    for group in dict.fromkeys(g for part in cfg.parts.values() for g in part.strategies):
        for name, node in group_strategies(group).items():
            role = "ablation" if group in cfg.ablation_groups else "main"
            node = {**node, **params.get(name, {})}
            strategies[name] = {"group": group, "role": role, **describe_strategy_config(node)}
    reference = None
    if cfg.reference_grid:
        grid = OmegaConf.load(ROOT / "configs" / "grid" / f"{cfg.reference_grid}.yaml")
        reference = OmegaConf.to_container(grid, resolve=False)["parts"]
    return {"strategies": strategies, "reference_parts": reference, "heads": policy_heads(cfg)}


def grid_record(cfg: BenchmarkConfig) -> dict:
    """The grid as run (what grid.json holds), with `describe_grid` and, when a registration is named, the
    deviations from it."""
    record = {**as_recorded(dataclasses.asdict(cfg)), **describe_grid(cfg)}  # grid.json's names
    record["root"] = portable_path(cfg.root)  # relative to the checkout: the same on every clone
    if cfg.registration:
        path = Path(cfg.registration)
        if not path.exists():
            raise FileNotFoundError(f"registration={path} does not exist: write it with register=true first")
        record["deviations"] = deviations(read_registration(path), record)
    return record


def save_grid(cfg: BenchmarkConfig, allow_deviations: bool = False) -> Path:
    """<meta>/grid.json (the root's, unless the grid names a `meta_dir`): `grid_record`. A run that deviates from its registration is refused unless
    `allow_deviations` (then the report lists each deviation): the protocol starts such a main run again
    on fresh seeds instead."""
    record = grid_record(cfg)
    if record.get("deviations") and not allow_deviations:
        raise ValueError(
            f"the grid deviates from its registration {cfg.registration}:\n  "
            + "\n  ".join(record["deviations"])
            + "\nrestore the registered design, or start the main run again on a fresh seed set and register "
            "it anew (allow_deviations=true runs it anyway and reports every deviation)"
        )
    path = cfg.meta / "grid.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record, indent=1))
    return path


def save_report_grid(cfg: BenchmarkConfig) -> Path:
    """grid.json for `report_only`: the grid as configured now, held against the registration the command
    names or, when it names none, the one the run's grid.json already names (a report regenerated without
    `registration=` must not drop it); deviations are listed, never refused (nothing runs)."""
    path = cfg.meta / "grid.json"
    if not cfg.registration and path.exists():
        named = json.loads(path.read_text()).get("registration")
        if named:
            cfg = dataclasses.replace(cfg, registration=named)
    return save_grid(cfg, allow_deviations=True)


def run(
    cfg: BenchmarkConfig, allow_deviations: bool = False, executor=None, only: list[str] | None = None
) -> dict[str, float]:
    """Run every job of the grid (of the parts in `only`, when given) not yet done, `cfg.jobs` at a time,
    dependencies first; {job: seconds} of those run. The skip and resume rules are the jobs' own
    (`vla.scheduler.is_done`, resumed trainings and evaluations), whatever `executor` (default: the grid's
    launcher) runs them."""
    jobs = plan(cfg, only=only)
    save_grid(cfg, allow_deviations)
    pool = (
        executor if executor is not None else make_executor(cfg.launcher, cfg.jobs, Path(cfg.root), cfg.slurm)
    )
    return run_jobs(jobs, Path(cfg.root), cfg.jobs, pool)
