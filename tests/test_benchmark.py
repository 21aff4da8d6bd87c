"""The benchmark grid: configs compose into valid train/evaluate jobs, the scheduler resumes and isolates
failures, the report's numbers come from the records, and the policy noise seed changes only the noise."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

import vla.benchmark as benchmark
from tests.conftest import CONFIG_DIR, compose_train
from vla.benchmark import BenchmarkConfig, GridPart, Job, benchmark_config, eval_seed, plan
from vla.envs.libero_tasks import OFFICIAL_STATES_SEED
from vla.eval.records import write_description, write_episodes_csv, write_records_csv
from vla.eval.rollout import policy_noise_seed
from vla.eval.stats import cluster_bootstrap_ci, holm_bonferroni, mcnemar_exact
from vla.evaluate import rollout_of
from vla.report.analysis import Analysis, wall_seconds
from vla.report.benchmark import write_report
from vla.report.sources import load_benchmark, load_run
from vla.train import validate
from vla.types import EpisodeResult, ReplanRecord

GRIDS = sorted(p.stem for p in (Path(CONFIG_DIR) / "grid").glob("*.yaml"))
FAST_GRIDS = {"cpu_subset", "full", "libero", "lift_vision", "paper_regime"}  # the rest: slow tier


def compose_benchmark(overrides: list[str]) -> BenchmarkConfig:
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("benchmark", overrides=["paths.root_dir=/tmp/bench-test", *overrides])
    return benchmark_config(cfg)


def overrides_of(job: Job) -> list[str]:
    return [a for a in job.argv[2:] if not a.startswith("hydra.run.dir=")]


@pytest.mark.parametrize(
    "grid", [g if g in FAST_GRIDS else pytest.param(g, marks=pytest.mark.slow) for g in GRIDS]
)
def test_every_grid_plans_jobs_that_compose(grid: str, tmp_path: Path) -> None:
    bench = compose_benchmark([f"grid={grid}"])
    jobs = plan(bench)
    trains = [j for j in jobs if j.name.startswith("train_")]
    evals = [j for j in jobs if not j.name.startswith("train_")]
    assert len(trains) == len(bench.train_seeds) * max(
        1, len(bench.policies)
    )  # per task when it has policies
    expected = sum(
        len(p.conditions) * len(p.train_seeds) * len(p.noise_seeds) * len(bench.policy_groups(p.tasks))
        for p in bench.parts.values()
    )
    assert len(evals) == expected and len({j.name for j in jobs}) == len(jobs)
    cfg = compose_train(overrides_of(trains[0]), tmp_path)  # the training job is a valid train.py call
    validate(cfg)
    assert cfg.callbacks.get("rollout_eval") is None  # the grid evaluates, not the training run
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        for job in evals[:: max(1, len(evals) // 4)]:  # and evaluations are valid evaluate.py calls
            ev = compose("evaluate", overrides=overrides_of(job))
            rollout = rollout_of(ev)  # the job's argv composes into one RolloutConfig
            assert ev.strategies and set(rollout.caps) == set(rollout.tasks)
            part = bench.parts[next(n for n in bench.parts if job.name.startswith(f"{n}_"))]
            expected = eval_seed(int(job.name.split("seed")[-1][0]), rollout.noise_seed, part.seed_set)
            assert rollout.seed == (OFFICIAL_STATES_SEED if part.initial_states == "official" else expected)
            condition = next(c for c in bench.conditions if f"_{c}_seed" in job.name)
            assert rollout.perturbation == (bench.conditions[condition] or None)
            assert (rollout.num_episodes, rollout.num_envs) == (part.episodes, bench.num_envs)
            assert (rollout.torch_threads, rollout.progress) == (1, False)


def test_the_inference_benchmark_renders_what_the_policy_sees() -> None:
    """A pixel grid's perf job runs bench_inference in the grid's evaluation env (its cameras), no other
    evaluation override (e.g. device=cuda, which bench_inference does not take)."""
    from vla.perf import perf_jobs

    jobs = {j.name: j for j in perf_jobs(compose_benchmark(["grid=lift_vision"]))}
    assert jobs["bench_inference"].argv[-1] == "env=robosuite_vision"
    assert jobs["bench_inference"].argv[-2] == "1"  # --threads 1, then the env
    vision = {j.name: j for j in perf_jobs(compose_benchmark(["grid=full_vision"]))}
    assert "device=cuda" not in vision["bench_inference"].argv
    low_dim = {j.name: j for j in perf_jobs(compose_benchmark(["grid=paper_regime"]))}
    assert not [a for a in low_dim["bench_inference"].argv if a.startswith("env=")]


def test_blocks_draw_distinct_initial_states() -> None:
    seeds = {eval_seed(t, n) for t in range(4) for n in range(8)}
    assert len(seeds) == 32


def test_bad_grid_is_named() -> None:
    part = {"strategies": ["aac"], "tasks": ["Lift"], "conditions": ["windy"], "train_seeds": [0]}
    with pytest.raises(ValueError, match=r"parts.main.conditions: \['windy'\]"):
        BenchmarkConfig("r", "e", {"main": {**part, "noise_seeds": [0], "episodes": 1}}, {"nominal": None})
    with pytest.raises(ValueError, match="reserved"):
        BenchmarkConfig(
            "r", "e", {"train": GridPart(["aac"], ["Lift"], ["nominal"], [0], [0], 1)}, {"nominal": None}
        )
    lift = GridPart(["aac"], ["Lift"], ["nominal"], [0], [0, 1], 1)
    with pytest.raises(ValueError, match=r"parts.b and parts.a both evaluate .*'Lift', 0, 1"):
        BenchmarkConfig(
            "r",
            "e",
            {"a": lift, "b": GridPart(["aac"], ["Lift"], ["nominal"], [0], [1], 1)},
            {"nominal": None},
        )
    with pytest.raises(ValueError, match="noise_seeds"):
        GridPart(["aac"], ["Lift"], ["nominal"], [0], [], 1)


def _fake(name: str, tmp: Path, code: str = "", after: list[str] | None = None) -> Job:
    done = tmp / f"{name}.done"
    body = code or f"open({str(done)!r}, 'w').write('ok')"
    return Job(name, [sys.executable, "-c", body], done, after or [])


def executor_for(kind: str, root: Path):
    """None: the local thread pool; submitit-local: submitit's LocalExecutor, what launcher=slurm uses
    with SLURM behind it (each job in a process of its own, its result sent back)."""
    if kind == "threads":
        return None
    import submitit

    executor = submitit.LocalExecutor(folder=root / "submitit")
    executor.update_parameters(timeout_min=10)
    return executor


@pytest.mark.parametrize("kind", ["threads", pytest.param("submitit-local", marks=pytest.mark.slow)])
def test_scheduler_resumes_and_isolates_failures(tmp_path: Path, monkeypatch, kind: str) -> None:
    jobs = [
        _fake("train_seed0", tmp_path),
        _fake("train_seed1", tmp_path, code="raise SystemExit(3)"),
        _fake("eval_a", tmp_path, after=["train_seed0"]),
        _fake("eval_b", tmp_path, after=["train_seed1"]),
    ]
    monkeypatch.setattr(benchmark, "plan", lambda cfg, only=None: jobs)
    bench = BenchmarkConfig(
        str(tmp_path), "e", {"p": GridPart(["aac"], ["Lift"], ["nominal"], [0], [0], 1)}, {"nominal": None}
    )
    with pytest.raises(
        RuntimeError, match=r"(?s)train_seed1: .*benchmark job train_seed1 failed \(exit 3\)"
    ) as err:
        benchmark.run(bench, executor=executor_for(kind, tmp_path))
    assert "eval_b: a job it depends on failed" in str(err.value)
    assert (tmp_path / "eval_a.done").exists() and not (tmp_path / "eval_b.done").exists()
    assert (tmp_path / "logs" / "train_seed1.log").read_text().startswith("$ ")
    jobs[1] = _fake("train_seed1", tmp_path)  # fixed: a rerun only runs what is not done
    jobs.append(_fake("eval_c", tmp_path, code="raise SystemExit(1)"))
    jobs[-1].done.write_text("finished by another invocation")  # must be skipped, not rerun
    timings = benchmark.run(bench, executor=executor_for(kind, tmp_path))
    assert set(timings) == {"train_seed1", "eval_b"}
    assert json.loads((tmp_path / "grid.json").read_text())["parts"]["p"]["tasks"] == ["Lift"]
    jobs[2] = _fake("eval_a", tmp_path, after=["train_seed0"])
    jobs[2].argv.append("--changed")  # its settings changed since it ran: it runs again
    assert set(benchmark.run(bench, executor=executor_for(kind, tmp_path))) == {"eval_a"}
    assert set(json.loads((tmp_path / "timings.json").read_text())) == {
        "train_seed0",
        "train_seed1",
        "eval_a",
        "eval_b",
    }


def test_cluster_bootstrap() -> None:
    assert cluster_bootstrap_ci([[[1.0] * 10, [1.0] * 10]]) == (1.0, 1.0)
    even = [[[1, 0] * 10, [1, 0] * 10]]
    split = [[[1] * 20, [0] * 20]]  # same rate, but the seeds disagree completely
    lo_e, hi_e = cluster_bootstrap_ci(even)
    lo_s, hi_s = cluster_bootstrap_ci(split)
    assert lo_e < 0.5 < hi_e and hi_s - lo_s > 2 * (hi_e - lo_e)
    assert cluster_bootstrap_ci(split, seed=3) == cluster_bootstrap_ci(split, seed=3)
    with pytest.raises(ValueError, match="task 0"):
        cluster_bootstrap_ci([[[]]])


def test_noise_seed_zero_keeps_the_episode_seed() -> None:
    assert policy_noise_seed(123, 0) == 123
    assert len({policy_noise_seed(123, n) for n in range(5)}) == 5


def _write_block(root: Path, part: str, cond: str, t: int, n: int, outcomes: dict[str, list[bool]]) -> None:
    task_dir = root / part / cond / f"seed{t}" / f"noise{n}" / "Lift"
    results, records = [], {}
    for strategy, wins in outcomes.items():
        for i, ok in enumerate(wins):
            results.append(EpisodeResult("Lift", strategy, i, 100 * t + 10 * n + i, ok, 50, 5, 5))
        extra = {"h_entropy": 4, "xi": 6, "bound": "xi", "entropy": [0.1] * 16} if strategy == "aac" else {}
        records[strategy] = [
            ReplanRecord(0, i, 0, 0, 6 if strategy == "aac" else 16, 1, 2.0, dict(extra))
            for i in range(len(wins))
        ]
        if strategy == "aac":
            records[strategy].append(
                ReplanRecord(0, 0, 1, 6, 3, 1, 2.0, {**extra, "h_entropy": 8, "xi": 3, "bound": "entropy"})
            )
    write_episodes_csv(results, task_dir / "episodes.csv")
    write_records_csv(records, "Lift", task_dir / "records.csv")
    write_description(task_dir.parent, 16, {s: KINDS[s] for s in outcomes}, "fixed_h16")


# what each strategy is comes from the descriptions beside the records, never from the names
KINDS = {
    "fixed_h16": {"kind": "fixed", "h": 16, "num_samples": 1},
    "fixed_h4": {"kind": "fixed", "h": 4, "num_samples": 1},
    "aac": {"kind": "aac", "num_samples": 20, "alpha": 3.0},
    "short": {"kind": "fixed", "h": 2, "num_samples": 1},
    "fixed_h8": {"kind": "ema", "h": 8, "num_samples": 1},
    "ours": {"kind": "relative", "num_samples": 20, "tau": 1.0, "execute": "medoid"},
}


def test_a_report_joins_a_folder_of_other_files_only_alongside_and_leaves_them_whole(tmp_path: Path) -> None:
    """docs/libero: a README, the registration and the pilot's report stay byte for byte beside the main one."""
    from tests.test_output_safety import snapshot, user_folder
    from vla.utils.io import OUTPUT_MARKER, OutputExistsError, atomic_dir, output_kind, write_output_marker

    records, docs = tmp_path / "run", tmp_path / "libero"
    _write_block(records, "main", "nominal", 0, 0, {"fixed_h16": [True, False] * 3, "aac": [True] * 6})
    before = user_folder(docs)
    with pytest.raises(OutputExistsError, match=r"holds notes\.txt"):
        write_report(records, docs)  # not without alongside
    assert snapshot(docs) == before and output_kind(docs) is None
    write_report(records, docs, alongside=True)
    after = snapshot(docs)
    assert {k: after[k] for k in before} == before and output_kind(docs) == "report"
    assert {"results.md", "results.json"} <= set(after) and (docs / "records" / "main").is_dir()
    with pytest.raises(OutputExistsError, match="previous report"):
        write_report(records, docs, alongside=True)  # joined once: a rebuild is an overwrite
    write_report(records, docs, overwrite=True)
    assert {k: snapshot(docs)[k] for k in before} == before

    taken = tmp_path / "taken"
    theirs = user_folder(taken)
    (taken / "results.md").write_text("their results")
    with pytest.raises(OutputExistsError, match=r"taken already holds results\.md, which a report writes"):
        write_report(records, taken, alongside=True)
    assert snapshot(taken) == {**theirs, "results.md": b"their results"} and output_kind(taken) is None
    other = tmp_path / "other"
    user_folder(other)
    write_output_marker(other, "pretrained")
    with pytest.raises(OutputExistsError, match=r"already exists and holds .* not a report"):
        write_report(records, other, alongside=True)
    (other / OUTPUT_MARKER).write_text("{not json")  # a marker it cannot read is someone's file too
    with pytest.raises(OutputExistsError, match=r"already holds \.vla-output\.json"):
        write_report(records, other, alongside=True)

    failing = tmp_path / "failing"
    theirs = user_folder(failing)
    with pytest.raises(FileNotFoundError):  # no records: what it wrote goes, the folder stays theirs
        write_report(tmp_path / "no_such_run", failing, alongside=True)
    assert snapshot(failing) == theirs and output_kind(failing) is None
    whole = atomic_dir(docs, "report", overwrite=True)  # a whole-folder writer never replaces it
    with pytest.raises(OutputExistsError, match="shares its folder with files vla did not write"), whole:
        pass
    assert {k: snapshot(docs)[k] for k in before} == before


def test_report_numbers_come_from_the_records(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    root = tmp_path / "run"
    truth = {}
    for t in (0, 1):
        for n in (0, 1):
            block = {
                s: list(rng.random(10) < p) for s, p in (("fixed_h16", 0.4), ("fixed_h4", 0.6), ("aac", 0.7))
            }
            truth[(t, n)] = block
            _write_block(root, "main", "nominal", t, n, block)
    text = write_report(root, tmp_path / "docs")
    assert (
        write_report(tmp_path / "docs" / "records", tmp_path / "again_docs") == text
    )  # rebuilt from the copy
    episodes, _records = load_benchmark(tmp_path / "docs" / "records")
    assert len(episodes) == 4 * 3 * 10 and (tmp_path / "docs" / "records" / "main").is_dir()
    wins = {s: sum(sum(b[s]) for b in truth.values()) for s in ("fixed_h16", "fixed_h4", "aac")}
    aac_row = next(line for line in text.splitlines() if line.startswith("| aac |"))
    assert f"{100 * wins['aac'] / 40:.1f} [" in aac_row
    a_only = sum(
        a and not b for blk in truth.values() for a, b in zip(blk["aac"], blk["fixed_h16"], strict=True)
    )
    b_only = sum(
        b and not a for blk in truth.values() for a, b in zip(blk["aac"], blk["fixed_h16"], strict=True)
    )
    row = next(line for line in text.splitlines() if "aac vs fixed_h16 |" in line)
    assert f"| 40 | {a_only} | {b_only} |" in row and f"{mcnemar_exact(a_only, b_only):.3g}" in row
    terms = next(line for line in text.splitlines() if line.startswith("| nominal | Lift | aac | 44 |"))
    assert "| 91% | 9% | 0% |" in terms  # 40 replans of 44 with xi 6 > h_entropy 4
    analysis = Analysis(load_run(tmp_path / "docs" / "records"))
    assert analysis.pairs("nominal", "aac", "fixed_h16")["n"] == 40
    assert analysis.compared_tasks("nominal") == ["Lift"]
    comparisons, _against_best = analysis.aac_comparisons()
    holm = holm_bonferroni([c.stats["p"] for c in comparisons])
    for c, p in zip(comparisons, holm, strict=True):  # Holm over the family, as data
        row = next(line for line in text.splitlines() if f"| {c.first} vs {c.second} |" in line)
        assert f"| {c.stats['p']:.3g} | {p:.3g} |" in row


def test_what_a_strategy_is_comes_from_its_description(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    outcomes = {s: list(rng.random(12) < 0.5) for s in ("short", "fixed_h8", "aac")}
    _write_block(tmp_path / "run", "main", "nominal", 0, 0, outcomes)
    analysis = Analysis(load_run(tmp_path / "run"))
    assert analysis.fixed_strategies() == {"short": 2}  # `fixed_h8` is an EMA blend here
    assert analysis.aac == "aac" and analysis.horizon == 16
    assert analysis.best_fixed("nominal") == "short"


def test_cells_count_their_pairs_when_an_arm_ran_in_one_condition_only() -> None:
    """`Analysis.by` is a defaultdict: looking up the tuned arm where it never ran (displaced) must not make
    that cell read 0 pairs; an episode with no outcome (its worker kept dying) leaves every strategy."""
    from vla.report.analysis import Analysis, base_success
    from vla.report.hypotheses import run_tests
    from vla.report.sources import Block, Episode, Run

    def episodes(condition: str, strategies: list[str], n: int, error_at: int | None = None) -> list[Episode]:
        block = Block("main", condition, 0, 0)
        return [
            Episode(
                block, EpisodeResult("Lift", s, i, i, i % 2 == 0, 50, 5, 5, "died" if i == error_at else None)
            )
            for s in strategies
            for i in range(n)
        ]

    rows = episodes("nominal", ["fixed_h16", "aac", "aac_pilot"], 10, error_at=3)
    rows += episodes("displaced", ["fixed_h16", "aac"], 8)
    kinds = {"fixed_h16": KINDS["fixed_h16"], "aac": KINDS["aac"], "aac_pilot": KINDS["aac"]}
    a = Analysis(Run(rows, {}, {s: {"role": "main", **k} for s, k in kinds.items()}, 16))
    run_tests(a)  # looks every arm up in every condition
    assert a.cell_sizes() == {("nominal", "Lift"): 9, ("displaced", "Lift"): 8}
    assert a.dropped == 1 and len(a.by[("nominal", "Lift", "aac")]) == 9
    cells = {c["condition"]: c for c in base_success(a)}
    assert cells["displaced"]["pairs"] == 8 and cells["nominal"]["pairs"] == 9
    assert cells["nominal"]["base_success_h16"] == pytest.approx(5 / 9) and cells["nominal"]["in_band"]
    assert cells["displaced"]["base_success_h16"] == 0.5 and cells["displaced"]["in_band"]


def test_a_run_short_of_its_plan_says_so_first(tmp_path: Path) -> None:
    """A report on a run in progress (or with failed jobs) leads with the cells short of the plan, a part
    not started included, and results.json marks it incomplete."""
    root = tmp_path / "run"
    _write_block(root, "main", "nominal", 0, 0, {"fixed_h16": [True, False] * 5, "aac": [False, True] * 5})
    part = {"strategies": ["g"], "tasks": ["Lift"], "train_seeds": [0], "episodes": 10, "seed_set": "main"}
    grid = {
        "experiment": "x",
        "parts": {
            "main": {**part, "conditions": ["nominal"], "noise_seeds": [0, 1]},
            "main_displaced": {**part, "conditions": ["displaced"], "noise_seeds": [0]},
        },
    }
    (root / "grid.json").write_text(json.dumps(grid))
    text = write_report(root, tmp_path / "docs")
    short = ["displaced/Lift: 0 of 10", "nominal/Lift: 10 of 20"]
    assert text.split("\n")[2] == (
        f"**Incomplete run: 2 cell(s) have fewer paired episodes than planned ({'; '.join(short)}). "
        "The numbers below cover what has run; rerun the command to finish it.**"
    )
    assert "| nominal | Lift | 20 | 10 |" in text and "| displaced | Lift | 10 | — |" in text
    results = json.loads((tmp_path / "docs" / "results.json").read_text())
    assert not results["complete"] and results["incomplete_cells"] == short


def test_wall_time_counts_overlapping_invocations_once() -> None:
    runs = [{"started": 0, "seconds": 100}, {"started": 50, "seconds": 100}, {"started": 300, "seconds": 10}]
    assert wall_seconds(runs) == 160


def test_registered_primary_tests_and_results_json(tmp_path: Path) -> None:
    """P1 (aac - fixed_h16) and P2 (aac - the fixed h chosen on pilot states) on the main part's cells only:
    the numbers in results.json come from the records, the test is the stratified sign-flip."""
    from vla.eval.stats import stratified_sign_flip

    rng = np.random.default_rng(3)
    root = tmp_path / "run"
    main = {s: list(rng.random(30) < p) for s, p in (("fixed_h16", 0.5), ("fixed_h4", 0.6), ("aac", 0.7))}
    _write_block(root, "main", "nominal", 0, 0, main)
    # pilot states come from another seed set: other initial-state seeds; never part of P1/P2
    _write_block(root, "pilot", "nominal", 0, 1, {s: [True] * 5 for s in main})
    grid = {
        "experiment": "x",
        "parts": {
            "main": {
                "strategies": ["g"],
                "tasks": ["Lift"],
                "conditions": ["nominal"],
                "train_seeds": [0],
                "noise_seeds": [0],
                "episodes": 30,
                "seed_set": "main",
            },
            "pilot": {
                "strategies": ["g"],
                "tasks": ["Lift"],
                "conditions": ["nominal"],
                "train_seeds": [0],
                "noise_seeds": [0],
                "episodes": 5,
                "seed_set": "pilot",
            },
        },
        "primary": [
            {"name": "P1", "comparison": "aac - fixed_h16"},
            {"name": "P2", "comparison": "aac - best_fixed_pilot"},
        ],
        "choices": {"best_fixed_h": {"Lift": "fixed_h4"}},
        "registration": "docs/preregistration.md",
        "deviations": [],
    }
    (root / "grid.json").write_text(json.dumps(grid))
    text = write_report(root, tmp_path / "docs")
    assert "Registration: `docs/preregistration.md`. No deviation from the registration." in text
    results = json.loads((tmp_path / "docs" / "results.json").read_text())
    assert results["complete"] and results["incomplete_cells"] == [] and "Incomplete run" not in text
    p1, p2 = results["primary"]
    for entry, second in ((p1, "fixed_h16"), (p2, "fixed_h4")):
        diffs = [float(a) - float(b) for a, b in zip(main["aac"], main[second], strict=True)]
        assert entry["pairs"] == 30 and entry["cells"][0]["second"] == second
        assert entry["difference_pp"] == pytest.approx(100 * np.mean(diffs), abs=0.01)
        assert entry["p"] == pytest.approx(stratified_sign_flip([diffs]))
        assert entry["ci95_pp"][0] <= entry["difference_pp"] <= entry["ci95_pp"][1]
        assert f"| **{entry['name']}** | {entry['comparison']} | mean of 1 cells | 30 |" in text
    assert results["preregistration"] == "docs/preregistration.md" and results["deviations"] == []
    assert {c["task"] for c in results["cells"]} == {"Lift"} and results["secondary"]


def test_a_confirmatory_grid_on_a_shared_root_tests_its_own_seed_set(tmp_path: Path) -> None:
    """A second registration on the main run's root (its policies and pilot records): its grid.json lives in
    its own meta_dir, and with seed_set=confirm its primary test reads the confirm part's pairs only."""
    rng = np.random.default_rng(5)
    root, meta = tmp_path / "run", tmp_path / "run" / "grids" / "second"
    _write_block(root, "main", "nominal", 0, 0, {"aac": [True] * 20, "fixed_h16": [False] * 20})
    confirm = {"ours": list(rng.random(24) < 0.8), "aac": list(rng.random(24) < 0.4)}
    _write_block(root, "confirm", "nominal", 0, 0, confirm)
    part = {"strategies": ["g"], "tasks": ["Lift"], "conditions": ["nominal"], "train_seeds": [0]}
    grid = {
        "experiment": "x",
        "parts": {
            "main": {**part, "noise_seeds": [0], "episodes": 20, "seed_set": "main"},
            "confirm": {**part, "noise_seeds": [0], "episodes": 24, "seed_set": "confirm"},
        },
        "primary": [{"name": "C1", "comparison": "ours - aac"}],
    }
    meta.mkdir(parents=True)
    (meta / "grid.json").write_text(json.dumps(grid))
    write_report(root, tmp_path / "docs", seed_set="confirm", meta_dir=meta)
    assert not (root / "grid.json").exists()
    assert json.loads((tmp_path / "docs" / "records" / "grid.json").read_text())["primary"] == grid["primary"]
    (c1,) = json.loads((tmp_path / "docs" / "results.json").read_text())["primary"]
    diffs = [float(a) - float(b) for a, b in zip(confirm["ours"], confirm["aac"], strict=True)]
    assert c1["pairs"] == 24 and c1["difference_pp"] == pytest.approx(100 * np.mean(diffs), abs=0.01)
    # the copy holds the confirm part only (no main states) and names its seed set: a rebuild tables the same
    copy = tmp_path / "docs" / "records"
    assert (copy / "confirm").is_dir() and not (copy / "main").exists()
    rebuilt = write_report(copy, tmp_path / "rebuilt")
    assert json.loads((tmp_path / "rebuilt" / "results.json").read_text())["primary"] == [c1]
    assert "on the cells of the confirm seed set only" in rebuilt
    # on the main seed set the registered test has no cell with both arms: said, not silently dropped
    text = write_report(root, tmp_path / "main_report", meta_dir=meta)
    (none,) = json.loads((tmp_path / "main_report" / "results.json").read_text())["primary"]
    assert none["pairs"] == 0 and none["difference_pp"] is None and none["p"] is None
    assert "| **C1** | ours - aac | no tabled cell ran both arms | 0 | not run | — |" in text


def test_a_grid_with_a_meta_dir_writes_its_grid_json_there(tmp_path: Path) -> None:
    from vla.benchmark import save_grid

    cfg = compose_benchmark([f"paths.log_dir={tmp_path}", "grid=paper_regime_relative"])
    assert cfg.meta == tmp_path / "benchmark" / "paper_regime" / "grids" / "paper_regime_relative"
    assert save_grid(cfg) == cfg.meta / "grid.json" and not (Path(cfg.root) / "grid.json").exists()


def test_a_retrained_checkpoint_reruns_its_evaluations(tmp_path: Path) -> None:
    import os
    import sys

    from vla.scheduler import Job, is_done, run_job

    ckpt = tmp_path / "last.ckpt"
    ckpt.write_text("weights v1")
    done = tmp_path / "metrics.json"
    job = Job("eval", [sys.executable, "-c", f"open({str(done)!r}, 'w').write('{{}}')"], done, inputs=[ckpt])
    assert not is_done(job)
    run_job(job, tmp_path / "logs")
    assert is_done(job)
    stat = ckpt.stat()
    os.utime(ckpt, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert is_done(job)  # trained again to the same bytes (a deterministic retraining, a fresh clone)
    ckpt.write_text("weights v2")  # trained again to other weights
    assert not is_done(job)
    ckpt.unlink()
    assert not is_done(job)


def test_trainings_share_the_cores_and_evaluations_keep_their_own_threads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two trainings on every core each ran 3 steps/s each here (20 alone): a training job gets its share."""
    from vla.scheduler import THREAD_VARIABLES, Job, run_job, threads_per_job

    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    assert [threads_per_job(n) for n in (1, 2, 3, 4, 8)] == [4, 2, 1, 1, 1]

    def seen(name: str, threads: int | None) -> dict:
        out = tmp_path / f"{name}.json"
        code = f"import json, os; json.dump({{v: os.environ.get(v) for v in {THREAD_VARIABLES!r}}}, open({str(out)!r}, 'w'))"
        done = out if not name.startswith("train_") else tmp_path / f"{name}_done.json"
        run_job(Job(name, [sys.executable, "-c", code], done), tmp_path / "logs", threads)
        return json.loads(out.read_text())

    assert set(seen("train_a", 2).values()) == {"2"}
    assert set(seen("eval_a", 2).values()) == {None}  # an evaluation names its own (torch_threads=1)
    assert set(seen("train_b", None).values()) == {None}  # SLURM, or run_job called alone: torch's default
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's choice stands
    assert seen("train_c", 2) == {"OMP_NUM_THREADS": "3", "MKL_NUM_THREADS": None}


def test_a_training_folder_is_resumed_only_by_the_command_that_started_it(tmp_path: Path) -> None:
    """A grid whose training settings changed (120 epochs instead of 60) must not go on from the old run's
    last.ckpt, nor overwrite it: the folder is refused, named, until it is moved away."""
    from vla.scheduler import Job, run_job

    out = tmp_path / "train" / "seed0"
    argv_file = tmp_path / "argv.txt"
    code = (
        "import sys, pathlib; p = pathlib.Path(sys.argv[2]); (p / 'checkpoints').mkdir(parents=True, exist_ok=True);"
        f" (p / 'checkpoints' / 'last.ckpt').write_text('w'); open({str(argv_file)!r}, 'w').write(' '.join(sys.argv[1:]))"
    )

    def training(*extra: str) -> Job:
        return Job("train_seed0", [sys.executable, "-c", code, "x", str(out), *extra], out / "done.json")

    run_job(training("epochs=60"), tmp_path / "logs")
    assert "ckpt_path" not in argv_file.read_text()
    with pytest.raises(RuntimeError, match=r"holds a training started by another command.*epochs=60"):
        run_job(training("epochs=120"), tmp_path / "logs")
    assert (out / "checkpoints" / "last.ckpt").read_text() == "w"  # left as it was
    (out / "done.json").unlink()  # the same command, interrupted: it resumes from its last.ckpt
    (out / "done.job.json").unlink()
    run_job(training("epochs=60"), tmp_path / "logs")
    assert argv_file.read_text().endswith(f"ckpt_path={out / 'checkpoints' / 'last.ckpt'}")
    (out / "done.json").unlink()
    (out / "done.job.json").unlink()  # interrupted again, now under another command: refused too
    with pytest.raises(RuntimeError, match="another command"):
        run_job(training("epochs=120"), tmp_path / "logs")


def test_the_records_beside_a_report_put_back_resume_the_grid(tmp_path: Path) -> None:
    import shutil

    from vla.report.sources import copy_records
    from vla.scheduler import is_done, run_job

    root, ckpt = tmp_path / "root", tmp_path / "epoch_029.ckpt"
    ckpt.write_bytes(b"weights")
    block = root / "main" / "nominal" / "seed0" / "noise0"
    rows = [EpisodeResult("Lift", "aac", 0, 7, True, 40, 3, 60, None)]
    write_episodes_csv(rows, block / "Lift" / "episodes.csv")
    done = block / "metrics_Lift.json"
    job = Job(
        "main_Lift", [sys.executable, "-c", f"open({str(done)!r}, 'w').write('{{}}')"], done, inputs=[ckpt]
    )
    run_job(job, root / "logs")
    copy_records(root, tmp_path / "report")
    shutil.rmtree(root)  # a fresh clone: the outputs are gone, the committed records are not
    assert not is_done(job)
    shutil.copytree(tmp_path / "report" / "records", root)
    ckpt.write_bytes(b"weights")  # retrained to the same bytes
    assert is_done(job)


def test_libero4_checks_each_instruction_against_a_wrong_one_on_the_same_states() -> None:
    bench = compose_benchmark(["grid=libero4"])
    assert bench.conditions["wrong_instruction"] == {"instruction_shift": 1}
    assert sorted(bench.policy_tasks) == ["libero_10", "libero_goal", "libero_object", "libero_spatial"]
    assert {bench.caps[f"{suite}-0"] for suite in bench.policy_tasks} == {220, 280, 300, 520}
    evals = [j for j in plan(bench, only=["instruction_goal"]) if not j.name.startswith("train_")]
    seeds = {}
    for job in evals:
        args = dict(a.split("=", 1) for a in job.argv[2:])
        condition = "wrong" if "wrong_instruction" in job.name else "nominal"
        seeds.setdefault(job.name.split("_seed")[1][0], {})[condition] = args["seed"]
        assert ("instruction_shift" in args.get("perturbation", "")) == (condition == "wrong")
    assert len(evals) == 4 and all(s["nominal"] == s["wrong"] for s in seeds.values())


def test_only_trains_the_seeds_and_policies_its_parts_evaluate() -> None:
    bench = compose_benchmark(["grid=libero4", "parts.instruction_goal.train_seeds=[0]"])
    trains = [j.name for j in plan(bench, only=["instruction_goal"]) if j.name.startswith("train_")]
    assert trains == ["train_libero_goal_seed0"]  # not seed 1, which only the parts not run now evaluate
    every = [j.name for j in plan(bench) if j.name.startswith("train_")]
    assert len(every) == 8 and "train_libero_10_seed1" in every
