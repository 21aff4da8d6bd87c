"""The policy server under load, on this machine only (127.0.0.1): p50 / p99 latency and throughput for K
concurrent sessions, and memory over many requests on one session.

    python scripts/bench_serve.py [--ckpt PATH] [--sessions 1,4,8] [--requests 200] [--memory-requests 10000]

Without --ckpt the benchmark policy's architecture runs with random weights (timing depends on the
architecture, not the weights). The last line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def random_policy():
    from vla.models.mlp_head import MLPHeadConfig
    from vla.policy import FlowPolicy, PolicyConfig
    from vla.types import DataSpec

    keys = {"robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2, "object-state": 10}
    policy = FlowPolicy(
        PolicyConfig(state_keys=list(keys), horizon=16, head=MLPHeadConfig(hidden_dim=512, num_layers=3)),
        DataSpec(keys, action_dim=7),
    )
    policy.fit_normalizers(torch.randn(256, sum(keys.values())), torch.rand(256, 7) * 2 - 1)
    return policy.eval()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ckpt", default=None)
    parser.add_argument("--strategy", default="aac", choices=["aac", "fixed"])
    parser.add_argument("--sessions", default="1,4,8")
    parser.add_argument("--requests", type=int, default=200, help="per session")
    parser.add_argument("--memory-requests", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from vla.deploy.server import PolicyServer, ServeConfig
    from vla.inference.strategies import AdaptiveChunking, FixedChunk
    from vla.pretrained import load_any

    policy = load_any(args.ckpt) if args.ckpt else random_policy()
    make = (lambda: AdaptiveChunking(num_samples=20)) if args.strategy == "aac" else (lambda: FixedChunk(h=8))
    server = PolicyServer(policy, ServeConfig(port=0, max_sessions=64), make).start_in_thread()
    rng = np.random.default_rng(0)
    obs = {k: rng.normal(size=d).astype(np.float32) for k, d in policy.state_dims.items()}
    rows = []
    try:
        for k in [int(x) for x in args.sessions.split(",")]:
            clients = [WebsocketClientPolicy(host="127.0.0.1", port=server.port) for _ in range(k)]
            latencies: list[float] = []
            lock = threading.Lock()

            def drive(c, lat=latencies, lk=lock) -> None:
                mine = []
                for _ in range(args.requests):
                    t = time.perf_counter()
                    c.infer(obs)
                    mine.append((time.perf_counter() - t) * 1000)
                with lk:
                    lat.extend(mine)

            start = time.perf_counter()
            threads = [threading.Thread(target=drive, args=(c,)) for c in clients]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            seconds = time.perf_counter() - start
            rows.append(
                {
                    "sessions": k,
                    "requests": len(latencies),
                    "p50_ms": float(np.percentile(latencies, 50)),
                    "p99_ms": float(np.percentile(latencies, 99)),
                    "requests_per_s": len(latencies) / seconds,
                }
            )
            print(json.dumps(rows[-1]), flush=True)
            for c in clients:
                c._ws.close()
        client = WebsocketClientPolicy(host="127.0.0.1", port=server.port)
        marks = {}
        for i in range(args.memory_requests):
            client.infer(obs)
            if i + 1 in (1000, args.memory_requests):
                marks[i + 1] = rss_mb()
        client._ws.close()
    finally:
        server.stop()
    memory = {
        "requests": args.memory_requests,
        "rss_mb_after_1000": marks.get(1000),
        "rss_mb_at_end": marks.get(args.memory_requests),
    }
    print(json.dumps({"strategy": args.strategy, "load": rows, "memory": memory}))


if __name__ == "__main__":
    main()
