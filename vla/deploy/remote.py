"""A chunk sampler whose policy runs elsewhere: a sample-mode server (scripts/serve.py mode=sample, or
scripts/serve_lerobot.py for a LeRobot policy) over our websocket wire (openpi's msgpack-numpy frames).

`RemoteSampler(url)` is what every strategy and the evaluator take as a policy (vla.inference.sampler):
`sample_chunks(obs, N, seeds=...)` sends the rows the server reads (its announced state keys, cameras and
prompt), at most as many per request as the server announces (`max_rows`, `max_chunks`, and
`max_request_bytes` for the observation), and returns the N raw chunks of each row, with their normalized
form where the server has one. A row's chunks depend only on its seed, so a request is safe to resend:
after a closed connection (an idle timeout on the server) it reconnects once and sends it again.

Every reply is checked before a strategy sees it, as the robot side checks (vla.deploy.runner): [B, N, H, D]
as announced, finite, and inside the announced action bounds; anything else is an `UnsafeReply`, and a
refusal or failure the server names is a `RemoteError` with its words. Neither explicit noise nor
inpainting crosses the wire: real-time chunking refuses a remote sampler (vla.inference.sampler).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from vla.deploy.runner import UnsafeReply, bounds_from_metadata
from vla.deploy.wire import WireError, packb, unpackb
from vla.envs.features import canonical_name
from vla.inference.sampler import ChunkSamples

SCHEMES = ("ws://", "wss://")
MAX_REPLY_BYTES = 256 << 20  # what one reply frame may be: far above any announced max_chunks
OVERHEAD_BYTES = 4096  # a request's msgpack framing, seeds and prompt, beyond its arrays


class RemoteError(RuntimeError):
    """The server refused or failed a request (its text frame), or could not be reached."""


@dataclass
class Traffic:
    """Requests sent and the time they took: on the wire (send to reply) and the server's inference."""

    requests: int = 0
    rows: int = 0
    wire_ms: float = 0.0
    server_ms: float = 0.0

    def add(self, rows: int, wire_ms: float, server_ms: float) -> None:
        self.requests, self.rows = self.requests + 1, self.rows + rows
        self.wire_ms, self.server_ms = self.wire_ms + wire_ms, self.server_ms + server_ms

    def summary(self) -> dict:
        per = max(self.requests, 1)
        return {
            "requests": self.requests,
            "rows": self.rows,
            "wire_ms_per_request": round(self.wire_ms / per, 3),
            "server_ms_per_request": round(self.server_ms / per, 3),
        }


def check_url(url: str) -> str:
    if not isinstance(url, str) or not url.startswith(SCHEMES) or len(url) <= len("ws://"):
        raise ValueError(f"remote must be a websocket address ws://host:port (or wss://), got {url!r}")
    return url


def _connect_websocket(url: str, api_key: str | None, timeout_s: float):
    from websockets.sync.client import connect

    headers = {"Authorization": f"Api-Key {api_key}"} if api_key else None
    return connect(
        url, additional_headers=headers, open_timeout=timeout_s, max_size=MAX_REPLY_BYTES, compression=None
    )


class RemoteSampler:
    """A chunk sampler over the wire (module docstring). `connect(url, api_key, timeout_s)` opens a
    connection with `send(bytes)`, `recv(timeout)` and `close()`: injectable for tests."""

    supports_noise = False  # neither crosses the wire
    supports_inpainting = False

    def __init__(
        self,
        url: str,
        api_key: str | None = None,
        timeout_s: float = 30.0,
        connect: Callable | None = None,
    ) -> None:
        if not timeout_s > 0:
            raise ValueError(f"remote: timeout_s must be > 0 seconds, got {timeout_s}")
        self.url, self._api_key, self.timeout_s = check_url(url), api_key, timeout_s
        self._connect = connect or _connect_websocket
        self._lock = threading.Lock()
        self.traffic = Traffic()
        self._ws = None
        self.metadata = self._open()
        self._read_metadata(self.metadata)

    # the connection -------------------------------------------------------------------------------
    def _open(self) -> dict:
        try:
            self._ws = self._connect(self.url, self._api_key, self.timeout_s)
            metadata = unpackb(self._ws.recv(timeout=self.timeout_s))
        except (OSError, TimeoutError, WireError) as err:
            raise RemoteError(f"remote {self.url}: cannot connect ({type(err).__name__}: {err})") from None
        except Exception as err:  # websockets' handshake errors: a 401, a refused upgrade
            raise RemoteError(f"remote {self.url}: the server refused the connection ({err})") from None
        if not isinstance(metadata, dict):
            raise RemoteError(f"remote {self.url}: its first frame is not the server's metadata")
        return metadata

    def close(self) -> None:
        if self._ws is not None:
            self._ws.close()
            self._ws = None

    def __enter__(self) -> RemoteSampler:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # what the server announces --------------------------------------------------------------------
    def _read_metadata(self, meta: dict) -> None:
        where = f"remote {self.url}"
        if meta.get("mode") != "sample":
            raise ValueError(
                f"{where} serves mode {meta.get('mode')!r}, not 'sample': start it with mode=sample "
                "(scripts/serve.py mode=sample, or scripts/serve_lerobot.py) to run strategies here"
            )
        sampler = meta.get("sampler")
        try:
            self._horizon, self._action_dim = int(meta["horizon"]), int(meta["action_dim"])
            announced = {str(k): int(d) for k, d in meta["state_keys"].items()}
            self.inputs = dict(meta["inputs"])
            limits = {k: int(sampler[k]) for k in ("max_rows", "max_chunks", "max_request_bytes")}
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ValueError(
                f"{where}: its metadata lacks or mangles {err} (horizon, action_dim, "
                "state_keys, inputs, sampler.max_rows/max_chunks/max_request_bytes)"
            ) from None
        # read under canonical names (what a rollout gives), sent under the names the server announced (a
        # server started before features, or serve_lerobot's, announces the simulator's raw keys; its
        # cameras too)
        self.state_dims = {canonical_name(k): d for k, d in announced.items()}
        self._wire = dict(zip(self.state_dims, announced, strict=True))
        if min(self._horizon, self._action_dim, *limits.values()) < 1:
            raise ValueError(f"{where}: announces horizon, action_dim or request limits below 1: {meta}")
        self.max_rows, self.max_chunks, self.max_request_bytes = (
            limits["max_rows"],
            limits["max_chunks"],
            limits["max_request_bytes"],
        )
        self.bounds = bounds_from_metadata(meta)
        if self.bounds is None or len(self.bounds[0]) != self._action_dim:
            raise ValueError(f"{where}: announces no action_bounds for its {self._action_dim} action dims")
        self.deterministic = bool(sampler.get("deterministic", False))
        self.normalized_output = bool(sampler.get("normalized_output", False))
        self.strategy_metadata = dict(sampler.get("strategy_metadata") or {})
        announced_cameras = [k for k, v in self.inputs.items() if v.get("dtype") == "uint8"]
        self.cameras = [canonical_name(k) for k in announced_cameras]  # agentview_image: image.agentview
        self._wire.update(zip(self.cameras, announced_cameras, strict=True))
        self.prompt = "prompt" in self.inputs
        self.observation_keys = [*self.state_dims, *self.cameras, *(["instruction"] if self.prompt else [])]

    @property
    def horizon(self) -> int:
        return self._horizon

    @property
    def action_dim(self) -> int:
        return self._action_dim

    def identity(self) -> dict:
        """What names the served policy (an evaluation's resume key): the address and its `policy` entry."""
        return {"url": self.url, "policy": self.metadata.get("policy")}

    def describe_sampler(self) -> str:
        name = (self.metadata.get("policy") or {}).get("name", "a policy")
        return f"the remote sampler at {self.url} ({name})"

    # sampling -------------------------------------------------------------------------------------
    def sample_chunks(
        self, obs: Mapping, num_samples: int = 1, *, seeds: Sequence[int] | None = None
    ) -> ChunkSamples:
        """N chunks per row of `obs`, in as few requests as the server's limits allow. `seeds` (one per
        row) make them reproducible; without them each row gets a fresh random seed."""
        rows = self._rows(obs)
        if seeds is None:
            seeds = np.random.default_rng().integers(0, 2**31, rows).tolist()
        if len(seeds) != rows:
            raise ValueError(f"seeds has {len(seeds)} entries for a batch of {rows}")
        if not 1 <= num_samples <= self.max_chunks:
            raise ValueError(
                f"num_samples must be in [1, {self.max_chunks}] for {self.url}, got {num_samples}"
            )
        request = self._request(obs)
        parts = [
            self._ask(take(request, part), num_samples, [int(seeds[i]) for i in part])
            for part in self._split(request, rows, num_samples)
        ]
        return ChunkSamples(*(torch.cat([p[k] for p in parts]) for k in (0, 1)))

    def _rows(self, obs: Mapping) -> int:
        missing = [k for k in self.state_dims if k not in obs]
        if missing:
            raise ValueError(f"observation lacks key(s) {missing} that {self.url} reads (has {sorted(obs)})")
        return len(obs[next(iter(self.state_dims))])

    def _request(self, obs: Mapping) -> dict:
        """The rows as the server reads them: float32 states, uint8 cameras, the instruction as `prompt`."""
        request = {self._wire[k]: np.asarray(obs[k], dtype=np.float32) for k in self.state_dims}
        for key in self.cameras:
            if key not in obs:
                raise ValueError(
                    f"observation lacks camera {key!r} that {self.url} reads (has {sorted(obs)})"
                )
            request[self._wire[key]] = np.asarray(obs[key], dtype=np.uint8)
        if self.prompt:
            if "instruction" not in obs:
                raise ValueError(f"{self.url} is language-conditioned: the observation lacks `instruction`")
            request["prompt"] = [str(s) for s in obs["instruction"]]
        return request

    def _split(self, request: dict, rows: int, num_samples: int) -> list[list[int]]:
        """Row groups inside the server's limits: rows, rows x samples, and the request's bytes."""
        per_row = 256 + sum(
            v[0].nbytes if isinstance(v, np.ndarray) else max(len(x.encode()) for x in v)
            for v in request.values()
        )
        by_bytes = (self.max_request_bytes - OVERHEAD_BYTES) // per_row
        size = min(self.max_rows, self.max_chunks // num_samples, by_bytes)
        if size < 1:
            raise ValueError(
                f"one row of {per_row} bytes with {num_samples} samples exceeds what {self.url} takes a "
                f"request ({self.max_request_bytes} bytes, {self.max_chunks} chunks)"
            )
        return [list(range(i, min(i + size, rows))) for i in range(0, rows, size)]

    def _ask(self, request: dict, num_samples: int, seeds: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        frame = packb({**request, "num_samples": int(num_samples), "seeds": seeds})
        with self._lock:
            start = time.perf_counter()
            reply = self._exchange(frame)
            wire_ms = (time.perf_counter() - start) * 1000
            timing = reply.get("server_timing")
            server_ms = timing.get("infer_ms", 0.0) if isinstance(timing, dict) else 0.0
            self.traffic.add(
                len(seeds), wire_ms, float(server_ms) if isinstance(server_ms, int | float) else 0.0
            )
        raw, normalized = self._checked(reply, len(seeds), num_samples)
        return torch.from_numpy(normalized), torch.from_numpy(raw)

    def _exchange(self, frame: bytes) -> dict:
        """Send one request and read its reply; after a closed connection, reconnect and resend once."""
        from websockets.exceptions import ConnectionClosed

        for attempt in (0, 1):
            try:
                if self._ws is None:
                    self._open()
                self._ws.send(frame)
                message = self._ws.recv(timeout=self.timeout_s)
                break
            except ConnectionClosed as err:
                self._ws = None
                if attempt:
                    raise RemoteError(f"remote {self.url}: the connection closed ({err})") from None
            except TimeoutError:
                self.close()  # its late reply must not answer the next request
                raise RemoteError(f"remote {self.url}: no reply within {self.timeout_s:g} s") from None
        if isinstance(message, str):
            raise RemoteError(f"remote {self.url}: {message}")
        try:
            reply = unpackb(message)
        except WireError as err:
            raise UnsafeReply(f"remote {self.url}: a reply that is not msgpack-numpy ({err})") from None
        if not isinstance(reply, dict):
            raise UnsafeReply(f"remote {self.url}: a reply that is not a map")
        return reply

    def _checked(self, reply: dict, rows: int, num_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """raw and normalized [rows, N, H, D] float32 once every raw action is finite and inside the
        announced bounds; normalized repeats raw where the server has none."""
        shape = (rows, num_samples, self.horizon, self.action_dim)
        where = f"remote {self.url}"
        names = ("raw", "normalized") if self.normalized_output else ("raw",)
        out = {}
        for name in names:
            value = reply.get(name)
            if not isinstance(value, np.ndarray) or value.dtype.kind != "f" or value.shape != shape:
                got = list(value.shape) if isinstance(value, np.ndarray) else type(value).__name__
                raise UnsafeReply(f"{where}: reply `{name}` is {got}, expected float chunks {list(shape)}")
            if not np.all(np.isfinite(value)):
                raise UnsafeReply(f"{where}: reply `{name}` holds non-finite values: none used")
            out[name] = value.astype(np.float32, copy=False)
        low, high = self.bounds
        outside = (out["raw"] < low) | (out["raw"] > high)
        if outside.any():
            row, sample, step, dim = (int(i) for i in np.argwhere(outside)[0])
            raise UnsafeReply(
                f"{where}: row {row} sample {sample} action {step} dim {dim} is "
                f"{out['raw'][row, sample, step, dim]:.4g}, outside the announced bounds "
                f"[{low[dim]:.4g}, {high[dim]:.4g}]: none used"
            )
        return out["raw"], out.get("normalized", out["raw"])


def take(request: dict, rows: list[int]) -> dict:
    """The given rows of a request (arrays and lists, such as prompts)."""
    return {k: v[rows] if isinstance(v, np.ndarray) else [v[r] for r in rows] for k, v in request.items()}
