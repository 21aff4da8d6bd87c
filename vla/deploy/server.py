"""A policy behind a websocket, speaking openpi's protocol so `openpi_client.WebsocketClientPolicy` works
unchanged: on connect the server sends its metadata; each binary frame is a msgpack-numpy observation and
each reply a msgpack-numpy dict with `actions` [H or h, D]; a refused request gets a text frame with the
reason, and the connection stays open for the next one. In mode `sample` the server is a chunk sampler
for strategies that run on the client (vla.deploy.remote.RemoteSampler; the request and reply in
vla.deploy.session), and its metadata's `sampler` says what it offers.

Each connection has its own `Session` (strategy state, control step), freed when it disconnects.
Inference runs off the event loop, so a slow request never blocks it; the sampling calls of concurrent
sessions share forward passes (`vla.deploy.batcher`). At most `max_sessions` clients at once, each closed
after `idle_timeout_s` without a request served (refused frames do not count); at most `max_queue` requests
wait for inference, at most `max_requests_per_s` come from one client address, and a sampling call past
`inference_deadline_s` fails its request and frees the thread. Binds to
127.0.0.1 unless told otherwise; with an `api_key`, a client without the header
`Authorization: Api-Key <key>` is refused with HTTP 401 before any frame.
"""

from __future__ import annotations

import asyncio
import hmac
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from http import HTTPStatus

from vla.deploy.batcher import InferenceBatcher, ServedPolicy
from vla.deploy.session import MODES, RequestError, Session, camera_keys, needs_prompt
from vla.deploy.wire import WireError, packb, unpackb
from vla.inference.base import RolloutStrategy
from vla.inference.sampler import ChunkSampler, SamplerInfo
from vla.policy import ACTION_MARGIN
from vla.utils.limits import MAX_SAMPLES


@dataclass
class ServeConfig:
    host: str = "127.0.0.1"  # 0.0.0.0 exposes the policy to the network: set an api_key then
    port: int = 8000  # 0: any free port (tests)
    api_key: str | None = None
    mode: str = "strategy"  # chunk | strategy | sample (vla.deploy.session)
    max_sessions: int = 16
    max_request_bytes: int = 1 << 20  # larger frames get an error frame; 4x that closes the connection
    workers: int = 1  # inference threads shared by all sessions
    # a session that sends no request for this long is closed (code 1008, saying why): idle clients,
    # keepalive pings or not, cannot hold the slots that others need
    idle_timeout_s: float = 60.0
    # sessions' sampling calls that arrive within this window share one forward pass (vla.deploy.batcher),
    # up to batch_rows observations; false: each request runs its own, `workers` at a time
    batching: bool = True
    batch_window_ms: float = 2.0
    batch_rows: int = 64
    # fairness: requests waiting for inference across all sessions (beyond: "server busy" for that request),
    # and a rate per client address, shared by all its connections (requests/s, a token bucket with a burst
    # of 2 s worth; a 50 Hz robot replanning every step needs 50); null: no limit
    max_queue: int = 64
    max_requests_per_s: float | None = 100.0
    # a sampling call that runs longer fails its request ("server error: InferenceDeadline") and frees the
    # inference thread for the next one; null: no deadline
    inference_deadline_s: float | None = 10.0
    # mode sample: chunks (rows x samples) one request may ask for; a reply holds twice that many
    # [H, D] float32 arrays (raw and normalized): 4096 of 16 x 7 are 3.7 MB
    max_sample_chunks: int = 4096

    def __post_init__(self) -> None:
        if not self.idle_timeout_s > 0:
            raise ValueError(f"serve: idle_timeout_s must be > 0 seconds, got {self.idle_timeout_s}")
        if self.batch_window_ms < 0:
            raise ValueError(f"serve: batch_window_ms must be >= 0, got {self.batch_window_ms}")
        if self.max_requests_per_s is not None and not self.max_requests_per_s > 0:
            raise ValueError(f"serve: max_requests_per_s must be > 0 or null, got {self.max_requests_per_s}")
        if self.inference_deadline_s is not None and not self.inference_deadline_s > 0:
            raise ValueError(
                f"serve: inference_deadline_s must be > 0 seconds or null, got {self.inference_deadline_s}"
            )
        if self.mode not in MODES:
            raise ValueError(f"serve: mode must be one of {MODES}, got {self.mode!r}")
        names = (
            "max_sessions",
            "max_request_bytes",
            "workers",
            "batch_rows",
            "max_queue",
            "max_sample_chunks",
        )
        for name in names:
            if getattr(self, name) < 1:
                raise ValueError(f"serve: {name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.port < 65536:
            raise ValueError(f"serve: port must be in [0, 65535], got {self.port}")


class PolicyServer:
    def __init__(
        self,
        policy: ChunkSampler,
        cfg: ServeConfig,
        make_strategy: Callable[[], RolloutStrategy] | None = None,
        metadata: dict | None = None,
    ) -> None:
        self.policy, self.cfg, self.make_strategy = policy, cfg, make_strategy
        self.sessions: set[Session] = set()
        self._sessions_changed = threading.Condition()  # guards `sessions` for `wait_for_sessions`
        self.served = 0
        self.metadata = {
            "protocol": "openpi-websocket/msgpack-numpy",
            "mode": cfg.mode,
            "horizon": policy.horizon,
            "action_dim": policy.action_dim,
            "state_keys": {k: int(d) for k, d in policy.state_dims.items()},
            # what every reply's actions lie within (the robot side checks again before executing)
            "action_bounds": {
                "low": policy.action_bounds()[0].tolist(),
                "high": policy.action_bounds()[1].tolist(),
                "margin": float(getattr(policy, "action_margin", ACTION_MARGIN)),
            },
            "inputs": {  # every key a request carries, with its shape and dtype
                **{k: {"shape": [int(d)], "dtype": "float32"} for k, d in policy.state_dims.items()},
                **{k: {"shape": ["H", "W", 3], "dtype": "uint8"} for k in camera_keys(policy)},
                **({"prompt": {"shape": [], "dtype": "str"}} if needs_prompt(policy) else {}),
            },
            **({"sampler": sampler_metadata(policy, cfg)} if cfg.mode == "sample" else {}),
            **(metadata or {}),
        }
        self.batcher = (
            InferenceBatcher(policy, cfg.batch_window_ms / 1000, cfg.batch_rows, cfg.inference_deadline_s)
            if cfg.batching
            else None
        )
        self._rates: dict[str, tuple[RateLimit, int]] = {}  # per client address: its bucket, its connections
        self.waiting = 0  # requests handed to inference and not yet answered, over all sessions
        # batched: each session's thread waits on the batcher, which alone runs the policy
        threads = cfg.max_sessions if self.batcher else cfg.workers
        self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="vla-infer")
        self._server = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None

    # connection handling ----------------------------------------------------------------------------
    def _authorize(self, connection, request):
        if not self.cfg.api_key:
            return None
        values = request.headers.get_all("Authorization")
        given = values[0] if len(values) == 1 else ""  # none, or several (never pick one): unauthorized
        if not hmac.compare_digest(given.encode(), f"Api-Key {self.cfg.api_key}".encode()):
            return connection.respond(HTTPStatus.UNAUTHORIZED, "missing or wrong Authorization: Api-Key\n")
        return None

    async def _handle(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        if len(self.sessions) >= self.cfg.max_sessions:
            await ws.close(1013, f"server busy: {self.cfg.max_sessions} sessions already")
            return
        view = ServedPolicy(self.policy, self.batcher, self.cfg.inference_deadline_s)
        session = Session(
            view, self.cfg.mode, self.make_strategy, self.cfg.batch_rows, self.cfg.max_sample_chunks
        )
        with self._sessions_changed:
            self.sessions.add(session)
        loop = asyncio.get_running_loop()
        address = client_address(ws)
        bucket = self._join_rate(address)
        active = loop.time()  # the last request served: refused frames never count as activity
        try:
            await ws.send(packb(self.metadata))
            while True:
                try:
                    left = self.cfg.idle_timeout_s - (loop.time() - active)
                    if left <= 0:
                        raise asyncio.TimeoutError
                    message = await asyncio.wait_for(ws.recv(), left)
                except asyncio.TimeoutError:
                    await ws.close(
                        1008,
                        f"idle for {self.cfg.idle_timeout_s:g} s (no request served): closed to free the slot",
                    )
                    return
                if isinstance(message, str):
                    await ws.send("bad request: expected a binary msgpack frame, got text")
                    continue
                if len(message) > self.cfg.max_request_bytes:
                    await ws.send(f"bad request: {len(message)} bytes, at most {self.cfg.max_request_bytes}")
                    continue
                if bucket is not None and not bucket.take():
                    await ws.send(
                        f"rate limited: at most {self.cfg.max_requests_per_s:g} requests/s per client address"
                    )
                    continue
                if self.waiting >= self.cfg.max_queue:
                    await ws.send(f"server busy: {self.waiting} requests already wait for inference; retry")
                    continue
                self.waiting += 1
                try:
                    request = unpackb(message)
                    reply = await loop.run_in_executor(self._pool, session.handle, request)
                except (WireError, RequestError) as err:
                    await ws.send(f"bad request: {err}")
                    continue
                except Exception as err:  # the policy failed on this request: say so, keep serving
                    active = loop.time()  # a valid request, the server's failure
                    await ws.send(f"server error: {type(err).__name__}: {err}")
                    continue
                finally:
                    self.waiting -= 1
                self.served += 1
                active = loop.time()
                await ws.send(packb(reply))
        except ConnectionClosed:
            pass  # the client left, mid-request or not: its session goes below
        finally:
            self._leave_rate(address)
            with self._sessions_changed:
                self.sessions.discard(session)
                self._sessions_changed.notify_all()

    def _join_rate(self, address: str) -> RateLimit | None:
        """The address's shared bucket (made by its first connection), or None without a rate limit."""
        if not self.cfg.max_requests_per_s:
            return None
        bucket, count = self._rates.get(address) or (RateLimit(self.cfg.max_requests_per_s), 0)
        self._rates[address] = (bucket, count + 1)
        return bucket

    def _leave_rate(self, address: str) -> None:
        """Forget an address's bucket with its last connection: the table stays as small as the sessions."""
        if address not in self._rates:
            return
        bucket, count = self._rates[address]
        if count <= 1:
            del self._rates[address]
        else:
            self._rates[address] = (bucket, count - 1)

    def wait_for_sessions(self, at_most: int, timeout: float) -> bool:
        """Block until at most `at_most` sessions are open (a drain before shutdown, a test that a closed
        client's session is gone): whether that happened within `timeout` seconds."""
        with self._sessions_changed:
            return self._sessions_changed.wait_for(lambda: len(self.sessions) <= at_most, timeout)

    # lifecycle -----------------------------------------------------------------------------------------
    async def start(self):
        from websockets.asyncio.server import serve

        self._server = await serve(
            self._handle,
            self.cfg.host,
            self.cfg.port,
            process_request=self._authorize,
            compression=None,
            max_size=4 * self.cfg.max_request_bytes,
        )
        return self._server

    @property
    def port(self) -> int:
        return next(iter(self._server.sockets)).getsockname()[1]

    def serve_forever(self) -> None:
        async def main():
            await self.start()
            print(f"serving on ws://{self.cfg.host}:{self.port} (mode {self.cfg.mode})", flush=True)
            await self._server.serve_forever()

        asyncio.run(main())

    def start_in_thread(self) -> PolicyServer:
        """Serve from a background thread (tests, benchmarks, an in-process robot); returns once bound."""
        ready = threading.Event()

        def run() -> None:
            self._loop = asyncio.new_event_loop()
            self._loop.run_until_complete(self.start())
            ready.set()
            self._loop.run_forever()

        self._thread = threading.Thread(target=run, name="vla-serve", daemon=True)
        self._thread.start()
        if not ready.wait(30):
            raise RuntimeError("the policy server did not start within 30 s")
        return self

    def stop(self) -> None:
        if self._loop is not None and self._server is not None:

            async def close():
                self._server.close()
                await self._server.wait_closed()

            asyncio.run_coroutine_threadsafe(close(), self._loop).result(30)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(30)
        self._pool.shutdown(wait=False)
        if self.batcher is not None:
            self.batcher.close()


def sampler_metadata(policy: ChunkSampler, cfg: ServeConfig) -> dict:
    """What a sample-mode server offers a client's strategies (vla.inference.sampler): the request bounds,
    whether its N samples differ, and whether replies carry the normalized chunks. Noise and inpainting
    never cross the wire, so a remote sampler offers neither (real-time chunking refuses it)."""
    info = SamplerInfo.of(policy)
    return {
        "deterministic": info.deterministic,
        "normalized_output": info.normalized_output,
        "observation_keys": list(info.observation_keys),
        "max_rows": cfg.batch_rows,
        "max_samples": MAX_SAMPLES,
        "max_chunks": cfg.max_sample_chunks,
        "max_request_bytes": cfg.max_request_bytes,
        "strategy_metadata": dict(getattr(policy, "strategy_metadata", None) or {}),
    }


def client_address(ws) -> str:
    """The peer's host (its port differs per connection, so it cannot key a per-client limit)."""
    peer = getattr(ws, "remote_address", None)
    return str(peer[0]) if isinstance(peer, tuple) and peer else str(peer)


class RateLimit:
    """A token bucket: `rate` requests/s on average, bursts of up to 2 s worth."""

    def __init__(self, rate: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate, self.capacity, self.clock = rate, max(1.0, 2 * rate), clock
        self.tokens, self.last = self.capacity, clock()

    def take(self) -> bool:
        now = self.clock()
        self.tokens = min(self.capacity, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1:
            return False
        self.tokens -= 1
        return True
