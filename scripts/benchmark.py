"""Run the benchmark grid and write its report: `python scripts/benchmark.py [grid=cpu_subset] [overrides]`.

Trains configs/experiment/<experiment>.yaml once per training seed, evaluates every checkpoint on the grid
(configs/grid/<grid>.yaml), measures the Performance section (scripts/bench_*.py), then writes
<report_dir>/results.md from the per-episode records (copied beside it). Rerun the same command to resume
after an interruption; `report_only=true` only rewrites the report from what is on disk.
"""

import json
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from vla.benchmark import benchmark_config, run, run_perf
from vla.eval.benchmark_report import grid_description, write_report


@hydra.main(version_base="1.3", config_path="../configs", config_name="benchmark")
def main(cfg: DictConfig) -> None:
    bench = benchmark_config(cfg)
    start = time.time()
    if not cfg.report_only:
        run(bench)
        run_perf(bench)
    command = (cfg.command or "python scripts/benchmark.py " + " ".join(sys.argv[1:])).strip()
    log = Path(bench.root) / "invocations.json"
    invocations = json.loads(log.read_text()) if log.exists() else []
    if not cfg.report_only:
        invocations.append({"command": command, "started": start, "seconds": round(time.time() - start)})
        log.write_text(json.dumps(invocations, indent=1))
    hours = sum(i["seconds"] for i in invocations) / 3600
    header = [
        f"Reproduce with `{command}` (resumable: rerun it after an interruption). "
        f"Wall time of the run: {hours:.2f} h over {len(invocations)} invocation(s).",
        "",
        *grid_description(bench, Path(__file__).resolve().parents[1] / "configs/grid/full.yaml"),
    ]
    print(write_report(bench.root, cfg.report_dir, header=header))
    print(f"benchmark: {time.time() - start:.0f} s in this invocation; report in {cfg.report_dir}")


if __name__ == "__main__":
    main()
