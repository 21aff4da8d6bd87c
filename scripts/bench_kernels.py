"""Time the chunking kernels at the rollout's shapes (B envs x N samples x H steps x D dims).

These run once per replan on the control path, so their cost adds to every inference's latency; this
prints a table and, last, one JSON line for logs and CI.

    .venv/bin/python scripts/bench_kernels.py [--device cpu|cuda] [--repeats 300] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os

import torch

from vla.eval.bench import median_ms
from vla.inference.aac import select_chunk_size
from vla.inference.bid import bid_select
from vla.inference.relative import medoid_index, relative_chunk_size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument(
        "--threads", type=int, default=None, help="torch CPU threads (default: min(4, cores))"
    )
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--horizon", type=int, default=16)
    args = parser.parse_args()

    # The kernels are many small ops: beyond a few threads, OpenMP fork/join costs more than it saves.
    torch.set_num_threads(args.threads or min(4, os.cpu_count() or 1))
    device = torch.device(args.device)
    cuda = device.type == "cuda"
    b, n, h, d = args.batch, args.samples, args.horizon, 7
    gen = torch.Generator().manual_seed(0)
    strong = (0.3 * torch.randn(b, n, h, d, generator=gen)).to(device)
    weak = (0.3 * torch.randn(b, n, h, d, generator=gen)).to(device)
    prior = (0.3 * torch.randn(b, h // 2, d, generator=gen)).to(device)

    results = {
        "aac_ms": median_ms(lambda: select_chunk_size(strong), args.repeats, warmup=20, sync=cuda),
        "bid_ms": median_ms(lambda: bid_select(strong, None, None), args.repeats, warmup=20, sync=cuda),
        "bid_weak_prior_ms": median_ms(
            lambda: bid_select(strong, weak, prior), args.repeats, warmup=20, sync=cuda
        ),
        "relative_ms": median_ms(lambda: relative_chunk_size(strong), args.repeats, warmup=20, sync=cuda),
        "medoid_ms": median_ms(lambda: medoid_index(strong), args.repeats, warmup=20, sync=cuda),
    }
    print(f"device={device} threads={torch.get_num_threads()} B={b} N={n} H={h} D={d} repeats={args.repeats}")
    print(f"{'kernel':<22}{'median ms':>10}")
    for name, value in results.items():
        print(f"{name.removesuffix('_ms'):<22}{value:>10.3f}")
    summary = {"device": str(device), "B": b, "N": n, "H": h, "threads": torch.get_num_threads()}
    summary.update({key: round(value, 4) for key, value in results.items()})
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
