"""The policy server under load, on this machine only (127.0.0.1): requests/s and p50 / p99 latency for K
concurrent sessions, batched (vla.deploy.batcher) and unbatched, per model; then a soak: RSS over many
requests from 8 sessions while 8 flooding clients send garbage.

    python scripts/bench_serve.py [--models flow_mlp,groot_small] [--sessions 1,4,8,16] [--requests 40]
                                  [--soak-requests 10000] [--ckpt PATH]

Every session runs AAC with N = 20 samples (one forward pass of N chunks per request). Without --ckpt each
model config runs with random weights (timing depends on the architecture, not the weights). The last
line is JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

import numpy as np
import torch


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def request_of(policy, obs: dict) -> dict:
    """One client request from the benchmark observation (batch of one): what the policy reads (its state
    keys and cameras) and the prompt."""
    from vla.deploy.session import camera_keys

    keys = [*policy.state_dims, *camera_keys(policy)]
    return {**{k: np.asarray(obs[k][0]) for k in keys}, "prompt": obs["instruction"][0]}


def load(port: int, request: dict, k: int, requests: int) -> dict:
    """K sessions, each sending `requests` requests back to back; their latencies and the throughput."""
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    clients = [WebsocketClientPolicy(host="127.0.0.1", port=port) for _ in range(k)]
    latencies: list[float] = []
    lock = threading.Lock()

    def drive(c) -> None:
        mine = []
        for _ in range(requests):
            t = time.perf_counter()
            c.infer(request)
            mine.append((time.perf_counter() - t) * 1000)
        with lock:
            latencies.extend(mine)

    start = time.perf_counter()
    threads = [threading.Thread(target=drive, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    seconds = time.perf_counter() - start
    for c in clients:
        c._ws.close()
    return {
        "sessions": k,
        "requests": len(latencies),
        "requests_per_s": round(len(latencies) / seconds, 1),
        "p50_ms": round(float(np.percentile(latencies, 50)), 2),
        "p99_ms": round(float(np.percentile(latencies, 99)), 2),
    }


def soak(port: int, request: dict, total: int, sessions: int = 8, flooders: int = 8) -> dict:
    """`total` requests from `sessions` good clients while `flooders` clients send garbage frames."""
    from openpi_client.websocket_client_policy import WebsocketClientPolicy
    from websockets.sync.client import connect

    stop = threading.Event()
    garbage = 0

    def flood(i: int) -> None:
        nonlocal garbage
        rng = np.random.default_rng(i)
        with connect(f"ws://127.0.0.1:{port}", compression=None) as ws:
            ws.recv(timeout=30)
            while not stop.is_set():
                ws.send(rng.bytes(int(rng.integers(1, 512))))
                ws.recv(timeout=30)
                garbage += 1

    flooding = [threading.Thread(target=flood, args=(i,), daemon=True) for i in range(flooders)]
    for t in flooding:
        t.start()
    before = rss_mb()
    clients = [WebsocketClientPolicy(host="127.0.0.1", port=port) for _ in range(sessions)]
    marks = {}

    def drive(c, n: int) -> None:
        for _ in range(n):
            c.infer(request)

    per = total // sessions
    for step in (per // 10, per - per // 10):  # a tenth first (warm), then the rest
        threads = [threading.Thread(target=drive, args=(c, step)) for c in clients]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        marks[len(marks)] = rss_mb()
    stop.set()
    for t in flooding:
        t.join(30)
    return {
        "requests": per * sessions,
        "garbage_frames": garbage,
        "rss_mb_before": round(before, 1),
        "rss_mb_after_a_tenth": round(marks[0], 1),
        "rss_mb_at_end": round(marks[1], 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ckpt", default=None, help="one checkpoint instead of --models")
    parser.add_argument("--models", default="flow_mlp,groot_small", help="configs/model/<name>.yaml")
    parser.add_argument("--sessions", default="1,4,8,16")
    parser.add_argument("--requests", type=int, default=40, help="per session")
    parser.add_argument("--samples", type=int, default=20, help="AAC's N")
    parser.add_argument("--soak-requests", type=int, default=10_000, help="0: no soak")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the server's forward passes")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from vla.deploy.server import PolicyServer, ServeConfig
    from vla.eval.bench import bench_policy
    from vla.inference.strategies import AdaptiveChunking

    def make():
        return AdaptiveChunking(num_samples=args.samples)

    models = [args.ckpt] if args.ckpt else args.models.split(",")
    rows, soaked = [], None
    for model in models:
        policy, obs, what = bench_policy(model, ckpt=args.ckpt) if args.ckpt else bench_policy(model)
        request = request_of(policy, obs)
        for batching in (False, True):
            cfg = ServeConfig(port=0, max_sessions=64, max_queue=256, batching=batching)
            server = PolicyServer(policy, cfg, make).start_in_thread()
            try:
                for k in [int(x) for x in args.sessions.split(",")]:
                    passes = server.batcher.passes if server.batcher else None
                    row = {
                        "model": model,
                        "batched": batching,
                        **load(server.port, request, k, args.requests),
                    }
                    if server.batcher:
                        row["rows_per_pass"] = round(
                            row["requests"] / max(1, server.batcher.passes - passes), 2
                        )
                    rows.append(row)
                    print(json.dumps(row), flush=True)
                if batching and soaked is None and args.soak_requests:
                    soaked = {"model": model, **soak(server.port, request, args.soak_requests)}
                    print(json.dumps({"soak": soaked}), flush=True)
            finally:
                server.stop()
        print(f"{what}: done", flush=True)
    print(f"\n{'model':<14} {'K':>3} {'batched':>8} {'req/s':>8} {'p50 ms':>8} {'p99 ms':>8}")
    for r in rows:
        print(
            f"{r['model']:<14} {r['sessions']:>3} {r['batched']!s:>8} {r['requests_per_s']:>8} "
            f"{r['p50_ms']:>8} {r['p99_ms']:>8}"
        )
    print(json.dumps({"samples": args.samples, "threads": args.threads, "load": rows, "soak": soaked}))


if __name__ == "__main__":
    main()
