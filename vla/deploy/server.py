"""A policy behind a websocket, speaking openpi's protocol so `openpi_client.WebsocketClientPolicy` works
unchanged: on connect the server sends its metadata; each binary frame is a msgpack-numpy observation and
each reply a msgpack-numpy dict with `actions` [H or h, D]; a refused request gets a text frame with the
reason, and the connection stays open for the next one.

Each connection has its own `Session` (strategy state, control step), freed when it disconnects.
Inference runs in a small thread pool so a slow request never blocks the event loop; at most
`max_sessions` clients at once. Binds to 127.0.0.1 unless told otherwise; with an `api_key`, a client
without the header `Authorization: Api-Key <key>` is refused with HTTP 401 before any frame.
"""

from __future__ import annotations

import asyncio
import hmac
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from http import HTTPStatus

from vla.deploy.session import MODES, RequestError, Session, camera_keys
from vla.deploy.wire import WireError, packb, unpackb
from vla.inference.base import RolloutStrategy
from vla.policy import FlowPolicy


@dataclass
class ServeConfig:
    host: str = "127.0.0.1"  # 0.0.0.0 exposes the policy to the network: set an api_key then
    port: int = 8000  # 0: any free port (tests)
    api_key: str | None = None
    mode: str = "strategy"  # chunk | strategy (vla.deploy.session)
    max_sessions: int = 16
    max_request_bytes: int = 1 << 20  # larger frames get an error frame; 4x that closes the connection
    workers: int = 1  # inference threads shared by all sessions
    # a session that sends no request for this long is closed (code 1008, saying why): idle clients,
    # keepalive pings or not, cannot hold the slots that others need
    idle_timeout_s: float = 60.0

    def __post_init__(self) -> None:
        if not self.idle_timeout_s > 0:
            raise ValueError(f"serve: idle_timeout_s must be > 0 seconds, got {self.idle_timeout_s}")
        if self.mode not in MODES:
            raise ValueError(f"serve: mode must be one of {MODES}, got {self.mode!r}")
        for name in ("max_sessions", "max_request_bytes", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"serve: {name} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.port < 65536:
            raise ValueError(f"serve: port must be in [0, 65535], got {self.port}")


class PolicyServer:
    def __init__(
        self,
        policy: FlowPolicy,
        cfg: ServeConfig,
        make_strategy: Callable[[], RolloutStrategy] | None = None,
        metadata: dict | None = None,
    ) -> None:
        self.policy, self.cfg, self.make_strategy = policy, cfg, make_strategy
        self.sessions: set[Session] = set()
        self.served = 0
        self.metadata = {
            "protocol": "openpi-websocket/msgpack-numpy",
            "mode": cfg.mode,
            "horizon": policy.horizon,
            "action_dim": policy.action_dim,
            "state_keys": {k: int(d) for k, d in policy.state_dims.items()},
            "inputs": {  # every key a request carries, with its shape and dtype
                **{k: {"shape": [int(d)], "dtype": "float32"} for k, d in policy.state_dims.items()},
                **{k: {"shape": ["H", "W", 3], "dtype": "uint8"} for k in camera_keys(policy)},
                **({"prompt": {"shape": [], "dtype": "str"}} if getattr(policy, "encoder", None) else {}),
            },
            **(metadata or {}),
        }
        self._pool = ThreadPoolExecutor(max_workers=cfg.workers, thread_name_prefix="vla-infer")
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
        session = Session(self.policy, self.cfg.mode, self.make_strategy)
        self.sessions.add(session)
        loop = asyncio.get_running_loop()
        try:
            await ws.send(packb(self.metadata))
            while True:
                try:
                    message = await asyncio.wait_for(ws.recv(), self.cfg.idle_timeout_s)
                except asyncio.TimeoutError:
                    await ws.close(1008, f"idle for {self.cfg.idle_timeout_s:g} s: closed to free the slot")
                    return
                if isinstance(message, str):
                    await ws.send("bad request: expected a binary msgpack frame, got text")
                    continue
                if len(message) > self.cfg.max_request_bytes:
                    await ws.send(f"bad request: {len(message)} bytes, at most {self.cfg.max_request_bytes}")
                    continue
                try:
                    request = unpackb(message)
                    reply = await loop.run_in_executor(self._pool, session.handle, request)
                except (WireError, RequestError) as err:
                    await ws.send(f"bad request: {err}")
                    continue
                except Exception as err:  # the policy failed on this request: say so, keep serving
                    await ws.send(f"server error: {type(err).__name__}: {err}")
                    continue
                self.served += 1
                await ws.send(packb(reply))
        except ConnectionClosed:
            pass  # the client left, mid-request or not: its session goes below
        finally:
            self.sessions.discard(session)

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
