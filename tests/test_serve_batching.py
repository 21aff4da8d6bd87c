"""Sessions batched together: K sessions' sampling calls share one forward pass, and each session's actions
stay those it gets alone (its own seeds, its own strategy state); fairness: a bounded queue and an optional
per-connection rate limit."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.helpers import tiny_flow_policy
from vla.deploy.batcher import InferenceBatcher, ServedPolicy
from vla.deploy.server import PolicyServer, RateLimit, ServeConfig
from vla.deploy.session import Session
from vla.deploy.wire import packb, unpackb
from vla.inference.strategies import AdaptiveChunking, FixedChunk

sync_client = pytest.importorskip("websockets.sync.client")


def obs(i: int) -> dict:
    rng = np.random.default_rng(i)
    return {"a": rng.normal(size=3).astype(np.float32), "b": rng.normal(size=2).astype(np.float32)}


def run_sessions(policy, make_strategy, k: int, rounds: int) -> list[list[np.ndarray]]:
    """K sessions, each its own episode seed and observations, `rounds` requests each, in K threads that
    start every round together."""
    sessions = [Session(policy, "strategy", make_strategy) for _ in range(k)]
    barrier, out = threading.Barrier(k), [[] for _ in range(k)]

    def drive(i: int) -> None:
        for r in range(rounds):
            barrier.wait(30)
            request = {**obs(10 * i + r), **({"reset": True, "episode_seed": 7 + i} if r == 0 else {})}
            out[i].append(sessions[i].handle(request)["actions"])

    threads = [threading.Thread(target=drive, args=(i,)) for i in range(k)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return out


@pytest.mark.parametrize(
    "make_strategy", [lambda: AdaptiveChunking(num_samples=5, alpha=0.5), lambda: FixedChunk(h=3)]
)
def test_batched_sessions_act_as_they_do_alone(make_strategy) -> None:
    """A batch closes when its K rows are in (the window is long on purpose: no timing decides it), so
    every round is one forward pass of K sessions; each session's actions equal the unbatched ones."""
    policy, k, rounds = tiny_flow_policy(), 4, 3
    alone = run_sessions(policy, make_strategy, k, rounds)
    batcher = InferenceBatcher(policy, window_s=30.0, max_rows=k)
    try:
        batched = run_sessions(ServedPolicy(policy, batcher), make_strategy, k, rounds)
    finally:
        batcher.close()
    for mine, theirs in zip(alone, batched, strict=True):
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-5)
    assert (batcher.passes, batcher.rows) == (rounds, k * rounds)  # one pass of k sessions per round


def test_a_failing_batch_answers_every_waiting_session() -> None:
    class Broken:
        def sample_chunks(self, obs, num_samples=1, **kwargs):
            raise RuntimeError("the policy broke")

    batcher = InferenceBatcher(Broken(), window_s=30.0, max_rows=2)
    errors = []

    def call(i: int) -> None:
        try:
            batcher.sample_chunks({"a": np.zeros((1, 3), np.float32)}, 1, seeds=[i])
        except RuntimeError as err:
            errors.append(str(err))

    threads = [threading.Thread(target=call, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    batcher.close()
    assert errors == ["the policy broke"] * 2


def test_the_server_batched_and_unbatched_send_the_same_actions() -> None:
    replies = {}
    for batching in (False, True):
        s = PolicyServer(
            tiny_flow_policy(),
            ServeConfig(port=0, batching=batching, batch_window_ms=5.0),
            lambda: AdaptiveChunking(num_samples=5, alpha=0.5),
        ).start_in_thread()
        try:
            conns = [sync_client.connect(f"ws://127.0.0.1:{s.port}", compression=None) for _ in range(4)]
            for ws in conns:
                ws.recv(timeout=30)  # metadata
            got = [[] for _ in conns]

            def drive(i: int, ws, got=got) -> None:
                for r in range(3):
                    request = {
                        **obs(10 * i + r),
                        **({"reset": True, "episode_seed": 3 + i} if r == 0 else {}),
                    }
                    ws.send(packb(request))
                    got[i].append(unpackb(ws.recv(timeout=60))["actions"])

            threads = [threading.Thread(target=drive, args=(i, ws)) for i, ws in enumerate(conns)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(120)
            replies[batching] = got
            for ws in conns:
                ws.close()
        finally:
            s.stop()
    for mine, theirs in zip(replies[False], replies[True], strict=True):
        for a, b in zip(mine, theirs, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-5)


def test_a_full_queue_says_busy_and_a_rate_limit_refuses_the_excess() -> None:
    release = threading.Event()
    policy = tiny_flow_policy()
    real = policy.sample_chunks

    def slow(*args, **kwargs):
        release.wait(60)
        return real(*args, **kwargs)

    policy.sample_chunks = slow
    s = PolicyServer(policy, ServeConfig(port=0, max_queue=1, batching=False), lambda: FixedChunk(h=4))
    s.start_in_thread()
    try:
        first, second = (sync_client.connect(f"ws://127.0.0.1:{s.port}", compression=None) for _ in range(2))
        first.recv(timeout=30), second.recv(timeout=30)
        first.send(packb(obs(0)))  # waits on the slow policy
        for _ in range(1200):  # until the server has taken it in (no sleep decides the outcome)
            if s.waiting == 1:
                break
            release.wait(0.05)
        assert s.waiting == 1  # the first request is in, waiting on the held policy
        second.send(packb(obs(1)))
        assert "server busy" in second.recv(timeout=30)
        release.set()
        assert unpackb(first.recv(timeout=60))["actions"].shape == (4, 7)
        second.send(packb(obs(1)))
        assert unpackb(second.recv(timeout=60))["actions"].shape == (4, 7)  # served once there is room
    finally:
        release.set()
        s.stop()

    now = [0.0]
    bucket = RateLimit(2.0, clock=lambda: now[0])  # 2 requests/s, a burst of 4
    assert [bucket.take() for _ in range(5)] == [True] * 4 + [False]
    now[0] = 0.5  # half a second later: one more
    assert [bucket.take(), bucket.take()] == [True, False]
    with pytest.raises(ValueError, match="max_requests_per_s must be > 0"):
        ServeConfig(max_requests_per_s=0)
