"""Run the benchmark grid and write its report: `python scripts/benchmark.py [grid=cpu_subset] [overrides]`.

Trains configs/experiment/<experiment>.yaml once per training seed, evaluates every checkpoint on the grid
(configs/grid/<grid>.yaml), measures the Performance section (scripts/bench_*.py), then writes
<report_dir>/results.md from the per-episode records (copied beside it). Rerun the same command to resume
after an interruption; `report_only=true` only rewrites the report from what is on disk.
"""

import dataclasses
import json
import shlex
import sys
import time

import hydra
import yaml
from omegaconf import DictConfig

from vla.benchmark import benchmark_config, grid_record, run, save_report_grid
from vla.perf import run_perf
from vla.protocol import CHOSEN, censored_pilots, pilot_caps, pilot_choices
from vla.registration import register
from vla.report.benchmark import write_report
from vla.utils.cli import run_cli
from vla.utils.invocations import recorded_invocation


@hydra.main(version_base="1.3", config_path="../configs", config_name="benchmark")
def main(cfg: DictConfig) -> None:
    bench = benchmark_config(cfg)
    if cfg.get("choose"):  # what the pilot records give, to put in the grid's `choices`; nothing runs
        record = grid_record(dataclasses.replace(bench, registration=None))
        chosen = pilot_choices(bench.root, record)
        print(yaml.safe_dump({"choices": {k: chosen[k] for k in CHOSEN}}, sort_keys=False), end="")
        censored = censored_pilots(bench.root, record["parts"], bench.caps)
        if bench.fixed_caps:  # the tasks' own caps: what the pilot says of them, nothing to refit
            print(f"# fixed caps (the tasks' own); pilot successes in their last 10%: {json.dumps(censored)}")
            censored = []
        else:
            caps = pilot_caps(bench.root, record["parts"])
            print(f"# caps the pilot's successes allow (caps; vla.protocol.suggest_caps): {json.dumps(caps)}")
        if censored:  # register=true refuses these: the pilot's own cap may have cut longer successes off
            print(
                f"# pilot successes in the last 10% of their cap, rerun with a higher cap: {json.dumps(censored)}"
            )
        print(f"# from: {json.dumps(chosen['evidence'], sort_keys=True)}")
        return
    if cfg.get("register"):  # the design, written before the main run; nothing runs
        if not bench.registration:
            raise ValueError(
                "register=true needs registration=<path>, e.g. registration=docs/preregistration.md"
            )
        record = grid_record(dataclasses.replace(bench, registration=None))
        # raises on caps that misfit or were censored in the pilot, choices not the pilot's, shared states
        path, distinct = register(bench.root, record, bench.caps, bench.registration)
        print(f"seed sets disjoint (distinct initial states per set): {json.dumps(distinct)}")
        print(f"registered the design in {path}: commit it before the main run")
        return
    start = time.time()
    command = (cfg.command or shlex.join(["python", "scripts/benchmark.py", *sys.argv[1:]])).strip()
    if not cfg.report_only:
        # the report's wall time sums these, failed, interrupted and killed invocations included
        with recorded_invocation(bench.meta / "invocations.json", command):
            only = list(cfg.only) if cfg.get("only") else None
            run(bench, allow_deviations=bool(cfg.get("allow_deviations")), only=only)
            if cfg.get("perf", True):
                run_perf(bench)
    else:  # the report describes the grid as configured now (deviations from its registration listed)
        save_report_grid(bench)
    seed_set = cfg.get("report_seed_set")
    try:
        report = write_report(
            bench.root,
            cfg.report_dir,
            command=cfg.command,
            seed_set=seed_set,
            meta_dir=bench.meta,
            overwrite=True,
        )
    except FileNotFoundError as err:  # only the sweep has run: nothing the report tables has records
        report = (
            f"no report yet: {err}\n(the sweep's rates: python scripts/benchmark.py grid=<name> choose=true)"
        )
    print(report)
    print(f"benchmark: {time.time() - start:.0f} s in this invocation; report in {cfg.report_dir}")


if __name__ == "__main__":
    run_cli(main)
