"""The grid's rollout caps are `caps` (the grid's and a part's, issue #40 item 2): `horizons` in a grid config
is refused naming the new key, the jobs pass `caps=` to evaluate, and grid.json keeps the name it was
recorded with, so the committed records load as they are and a record written now reads the same way."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from tests.conftest import CONFIG_DIR
from vla.benchmark import benchmark_config, grid_record, plan
from vla.provenance import grid_config

ROOT = Path(__file__).resolve().parents[1]


def compose_benchmark(overrides: list[str]):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        return compose("benchmark", overrides=["paths.root_dir=/tmp/bench-test", *overrides])


def test_horizons_in_a_grid_config_is_refused_naming_caps() -> None:
    with pytest.raises(ValueError, match=r"^benchmark: 'horizons' is now 'caps' \(per-task rollout caps\)"):
        benchmark_config(compose_benchmark(["+horizons={Lift: 100}"]))
    with pytest.raises(ValueError, match=r"^benchmark: 'parts\.pilot\.horizons' is now 'parts\.pilot\.caps'"):
        benchmark_config(compose_benchmark(["grid=paper_regime", "+parts.pilot.horizons={Lift: 100}"]))


def test_the_caps_reach_the_jobs_and_grid_json_keeps_its_recorded_name() -> None:
    bench = benchmark_config(compose_benchmark(["grid=paper_regime"]))
    assert bench.caps["Stack"] == 720 and bench.parts["pilot"].caps["Stack"] == 600
    pilots = [j for j in plan(bench) if j.name.startswith("pilot_nominal_")]  # one policy per task
    caps = {a for j in pilots for a in j.argv if a.startswith(("caps=", "horizons="))}
    assert caps == {"caps={Lift:200}", "caps={Door:400}", "caps={Stack:600}", "caps={PickPlaceCan:700}"}
    record = json.loads(json.dumps(grid_record(bench)))
    assert "caps" not in record and record["horizons"] == bench.caps
    assert record["parts"]["pilot"]["horizons"] == bench.parts["pilot"].caps
    assert list(record)[:6] == ["root", "experiment", "parts", "conditions", "horizons", "train_overrides"]
    again = grid_config(record, Path("/tmp/bench-test"))  # a record read back: the same caps
    assert again.caps == bench.caps and again.parts["pilot"].caps == bench.parts["pilot"].caps


@pytest.mark.parametrize("path", sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("grid.json")))
def test_every_committed_grid_json_loads_with_its_caps(path: str, tmp_path: Path) -> None:
    record = json.loads((ROOT / path).read_text())
    grid = grid_config(record, tmp_path)
    assert grid.caps == (record.get("horizons") or {})
    assert {n: p.caps for n, p in grid.parts.items()} == {
        n: p.get("horizons") for n, p in record["parts"].items()
    }
