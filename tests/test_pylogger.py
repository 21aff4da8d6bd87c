"""The rank-zero logger (vla.utils.pylogger) and how every entry point ends (vla.utils.cli.run_cli): only
global rank zero records; a job that finishes, fails or is interrupted logs its run time and output
directory, once, and says nothing on the other ranks."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from hydra.types import RunMode
from omegaconf import OmegaConf

from vla.utils import cli, hydra_run
from vla.utils.pylogger import (
    LIGHTNING_RANK_MODULE,
    RANK_VARIABLES,
    RankZeroLogger,
    env_rank,
    get_logger,
    global_rank,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def rank(monkeypatch: pytest.MonkeyPatch):
    """Set this process's rank as a launcher would (no Lightning loaded): `rank(1)`."""
    monkeypatch.delitem(sys.modules, LIGHTNING_RANK_MODULE, raising=False)
    for key in RANK_VARIABLES:
        monkeypatch.delenv(key, raising=False)
    return lambda value: monkeypatch.setenv("RANK", str(value))


def test_only_global_rank_zero_records(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    for rank in (0, 1, 2):
        RankZeroLogger(logging.getLogger("vla.test"), rank=lambda rank=rank: rank).info("from rank %d", rank)
    assert [r.getMessage() for r in caplog.records] == ["from rank 0"]


def test_a_record_names_its_caller_not_the_adapter(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    get_logger("vla.test").warning("here")
    (record,) = caplog.records
    assert (record.name, record.funcName, Path(record.pathname).name) == (
        "vla.test",
        "test_a_record_names_its_caller_not_the_adapter",
        "test_pylogger.py",
    )


def test_the_rank_is_the_launcher_s_first_variable() -> None:
    assert env_rank({}) == 0
    assert env_rank({"LOCAL_RANK": "1"}) == 1
    assert env_rank({"RANK": "3", "LOCAL_RANK": "0", "SLURM_PROCID": "5"}) == 3  # global before local
    assert env_rank({"SLURM_PROCID": "5"}) == 5
    for bad in ("one", "-1", ""):
        with pytest.raises(ValueError, match=f"LOCAL_RANK={bad!r}: expected a process rank"):
            env_rank({"LOCAL_RANK": bad})


def test_lightning_s_rank_wins_once_lightning_has_loaded(monkeypatch: pytest.MonkeyPatch, rank) -> None:
    rank(0)
    assert global_rank() == 0
    fake = SimpleNamespace(rank_zero_only=SimpleNamespace(rank=2))  # what its strategy sets at set-up
    monkeypatch.setitem(sys.modules, LIGHTNING_RANK_MODULE, fake)
    assert global_rank() == 2
    del fake.rank_zero_only.rank  # loaded, rank not set yet: the environment's
    assert global_rank() == 0


def _returns() -> None:
    return None


def _fails() -> None:
    raise ValueError("the job's own error")


def _fails_as_hydra_reports_it() -> None:
    raise SystemExit(1)  # Hydra prints the job's exception and exits 1


def _is_interrupted() -> None:
    raise KeyboardInterrupt


def _is_interrupted_after_saying_what_it_kept() -> None:
    raise cli.ReportedInterrupt


ENDINGS = [
    (_returns, None, "finished", logging.INFO),
    (_fails, ValueError, "failed", logging.ERROR),
    (_fails_as_hydra_reports_it, SystemExit, "failed", logging.ERROR),
    (_is_interrupted, SystemExit, "interrupted", logging.WARNING),
    (_is_interrupted_after_saying_what_it_kept, SystemExit, "interrupted", logging.WARNING),
]


def _run(main, tmp_path: Path, raised: type[BaseException] | None, output_dir: Path | None) -> None:
    clock = iter([100.0, 162.5]).__next__  # started, ended
    if raised is None:
        cli.run_cli(main, tmp_path, clock=clock, output_dir=lambda: output_dir)
        return
    with pytest.raises(raised):
        cli.run_cli(main, tmp_path, clock=clock, output_dir=lambda: output_dir)


@pytest.mark.parametrize(
    ("main", "raised", "outcome", "level"), ENDINGS, ids=lambda v: getattr(v, "__name__", None)
)
def test_every_ending_logs_the_run_time_and_the_output_dir(
    main, raised, outcome: str, level: int, tmp_path: Path, monkeypatch, rank, caplog
) -> None:
    rank(0)
    monkeypatch.setattr(sys, "argv", ["script.py"])
    caplog.set_level(logging.INFO)
    _run(main, tmp_path, raised, tmp_path)
    ending = [(r.levelno, r.getMessage()) for r in caplog.records if r.name == "vla.utils.cli"]
    assert ending == [(level, f"{outcome} after 62.5 s; output in {tmp_path}")]


@pytest.mark.parametrize(
    ("main", "raised", "outcome", "level"), ENDINGS, ids=lambda v: getattr(v, "__name__", None)
)
def test_another_rank_logs_no_ending(
    main, raised, outcome: str, level: int, tmp_path: Path, monkeypatch, rank, caplog
) -> None:
    rank(1)
    monkeypatch.setattr(sys, "argv", ["script.py"])
    caplog.set_level(logging.DEBUG)
    _run(main, tmp_path, raised, tmp_path)
    assert [r.getMessage() for r in caplog.records if r.name == "vla.utils.cli"] == []


@pytest.mark.parametrize(
    ("main", "raised", "outcome", "level"), ENDINGS, ids=lambda v: getattr(v, "__name__", None)
)
def test_no_ending_where_no_job_started(
    main, raised, outcome: str, level: int, tmp_path: Path, monkeypatch, rank, caplog
) -> None:
    """`--help`, `--cfg job` or a bad override: Hydra started no job, and said what it had to."""
    rank(0)
    monkeypatch.setattr(sys, "argv", ["script.py"])
    caplog.set_level(logging.DEBUG)
    _run(main, tmp_path, raised, None)
    assert [r.getMessage() for r in caplog.records if r.name == "vla.utils.cli"] == []


def test_the_output_dir_is_the_run_s_or_the_sweep_s(tmp_path: Path, monkeypatch) -> None:
    """What configs/hydra/default.yaml's callback remembers: a run's directory as its job starts; a
    sweep's directory, which its jobs (in subdirectories) leave be."""
    monkeypatch.setattr(hydra_run, "_started", [])
    assert cli.hydra_output_dir() is None  # no job started (`--help`, a bad override)
    callback = hydra_run.RunDirectory()

    def job(mode: RunMode, output_dir: Path) -> None:
        config = {"hydra": {"mode": mode, "runtime": {"output_dir": str(output_dir)}}}
        callback.on_job_start(config=OmegaConf.create(config), task_function=_returns)

    job(RunMode.RUN, tmp_path / "run")
    assert cli.hydra_output_dir() == tmp_path / "run"
    callback.on_multirun_start(
        config=OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "sweep")}}})
    )
    job(RunMode.MULTIRUN, tmp_path / "sweep" / "0")
    assert cli.hydra_output_dir() == tmp_path / "sweep"


APP = """
import sys
from pathlib import Path

import hydra

from vla.utils.cli import run_cli


@hydra.main(version_base="1.3", config_path=".", config_name="app")
def main(cfg) -> None:
    print("the job's result")
    if cfg.fail:
        raise ValueError("the job's own error")


run_cli(main, Path(sys.argv[0]).parent)
"""
CONFIG = """
defaults:
  - hydra: default  # configs/hydra/default.yaml, found through the search path
  - _self_
hydra:
  searchpath: [file://{configs}]
fail: false
"""


@pytest.mark.parametrize(
    ("overrides", "rc", "ending", "where"),
    [
        (["hydra.run.dir=run"], 0, "[INFO] - finished after", "run"),
        (["hydra.run.dir=run", "fail=true"], 1, "[ERROR] - failed after", "run"),
        pytest.param(  # two jobs: the callback's sweep branch, once, outside `make test`
            ["-m", "hydra.sweep.dir=sweep", "+seed=0,1"], 0, "finished after", "sweep", marks=pytest.mark.slow
        ),  # (the line comes in Hydra's own format there)
    ],
    ids=["finished", "failed", "sweep"],
)
def test_a_hydra_job_logs_its_ending_on_the_console_and_in_its_log_file(
    tmp_path: Path, overrides: list[str], rc: int, ending: str, where: str
) -> None:
    """With the repo's Hydra settings: the ending names the run's directory (or the sweep's), and a job's
    exception, which Hydra reports itself, still ends it."""
    (tmp_path / "app.py").write_text(APP)
    (tmp_path / "app.yaml").write_text(CONFIG.format(configs=ROOT / "configs"))
    env = {k: v for k, v in os.environ.items() if k not in (*RANK_VARIABLES, "HYDRA_FULL_ERROR")}
    env["PYTHONPATH"] = str(ROOT)
    done = subprocess.run(
        [sys.executable, "app.py", *overrides],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == rc, done.stderr[-2000:]
    assert ("the job's own error" in done.stderr) is (rc == 1)
    assert "the job's result" in done.stdout
    (console,) = [x for x in done.stdout.splitlines() if f"{ending} " in x]
    assert console.endswith(f" s; output in {tmp_path / where}"), console
    if where == "run":  # a sweep's jobs each log to their own file; the ending follows the last of them
        (logged,) = [x for x in (tmp_path / "run" / "app.log").read_text().splitlines() if f"{ending} " in x]
        assert logged == console


# --- progress and diagnostics go through the logger; results stay printed ----------------------------


def _records(caplog: pytest.LogCaptureFixture, logger: str) -> list[tuple[int, str]]:
    return [(r.levelno, r.getMessage()) for r in caplog.records if r.name == logger]


@pytest.mark.parametrize("process_rank", [0, 1])
def test_a_datamodule_that_collects_says_so_once_not_once_per_node(
    process_rank: int, tmp_path: Path, monkeypatch, rank, caplog, capsys
) -> None:
    """prepare_data runs on local rank zero of every node; the line comes from global rank zero only."""
    import vla.data.datamodule as datamodule

    rank(process_rank)
    path = tmp_path / "Lift.hdf5"
    result = SimpleNamespace(num_demos=2, num_failed=1, mean_length=40.0, path=path)
    monkeypatch.setattr(datamodule, "collect_demos", lambda cfg: result)
    caplog.set_level(logging.INFO)
    dm = datamodule.DemoDataModule(dataset_path=str(path), num_demos=2, collect={"env": {"task": "Lift"}})
    dm.prepare_data()
    said = [(logging.INFO, f"collected 2 demos (1 failed attempts, mean length 40 steps) -> {path}")]
    assert _records(caplog, "vla.data.datamodule") == (said if process_rank == 0 else [])
    assert capsys.readouterr().out == ""


def test_a_damaged_shard_is_a_logged_warning(tmp_path: Path, rank, caplog, capsys) -> None:
    from vla.data.collect import _finished_attempts

    rank(0)
    (tmp_path / "ep_000003.failed").write_text("")
    (tmp_path / "ep_000004.hdf5").write_bytes(b"not hdf5")
    assert _finished_attempts(tmp_path) == {3: False}
    damaged = tmp_path / "ep_000004.hdf5"
    said = [
        (logging.WARNING, f"{damaged} is damaged (it does not open whole): collecting that episode again")
    ]
    assert _records(caplog, "vla.data.collect") == said and not damaged.exists()
    assert capsys.readouterr() == ("", "")


def test_the_benchmark_s_job_count_is_logged(tmp_path: Path, rank, caplog, capsys) -> None:
    from concurrent.futures import ThreadPoolExecutor

    from vla.scheduler import run_jobs

    rank(0)
    caplog.set_level(logging.INFO)
    assert run_jobs([], tmp_path, 1, ThreadPoolExecutor(1)) == {}
    said = f"benchmark: 0 jobs, 0 already done, 0 to run; logs in {tmp_path / 'logs'}"
    assert _records(caplog, "vla.scheduler") == [(logging.INFO, said)]
    assert capsys.readouterr().out == ""
