"""One client's state on the server: its strategy (queues, previous chunk, replan count) and control step,
and the checks an observation passes before it meets the policy. No networking here: the server feeds
requests in and sends replies out, so every rule is testable on plain dicts.

A request is one observation (the policy's state keys, each exactly [dim] or [1, dim], finite numbers), plus
optional controls: `reset` (a new episode; `episode_seed` seeds its sampling noise) and `delay` (control
steps the robot measured during the last inference, for RTC and AAC's delay-aware queue). A policy with a
frozen encoder also needs its cameras (uint8 [H, W, 3], row 0 at the top) and the instruction, as
openpi's `prompt` (or `instruction`).

- mode `chunk`: the reply's `actions` [H, D] are the model's chunk (one sample).
- mode `strategy`: `actions` [h, D] are what the configured strategy chose to execute from this
  observation until it wants the next one (h = 1 for temporal ensembling, h* for AAC), with its replan
  record. Its N samples are drawn server-side in one batch.
- mode `sample`: the policy as a chunk sampler (vla.inference.sampler), for a strategy that runs on the
  client (vla.deploy.remote.RemoteSampler). A request carries B observation rows (each state key [B, dim],
  cameras [B, H, W, 3], `prompt` one string or B), `num_samples` N and `seeds` (B integers); the reply's
  `raw` [B, N, H, D] are the N chunks of each row, each row's drawn from its own seed, and `normalized`
  the same chunks in the policy's normalized action space where it has one. At most `max_rows` rows and
  `max_chunks` = B * N chunks a request.

With a delay d > 0 (RTC, AAC's delay-aware queue), the last `overlap` = d actions of a reply are the ones
to execute while the next inference runs: the robot sends its next observation when it reaches them, and
the next reply starts after them (the strategy joins its new chunk there, as in the in-process rollouts).

Every reply's actions (in mode `sample`, every chunk) are checked before they leave: finite and inside the
policy's `action_bounds` (the training actions' range, widened by `vla.policy.ACTION_MARGIN`), which the
server announces too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping

import numpy as np

from vla.envs.features import canonical_name
from vla.inference.base import ChunkQueueStrategy, RolloutStrategy
from vla.inference.sampler import ChunkSampler, SamplerInfo
from vla.utils.limits import MAX_PROMPT_CHARS, MAX_SAMPLES

CONTROLS = ("reset", "episode_seed", "delay", "prompt")
SAMPLE_CONTROLS = ("prompt",)  # what a sample-mode request may carry beside its rows, num_samples and seeds
MAX_EPISODE_SEED = 2**40  # chunk mode seeds request k with episode_seed * 1_000_003 + k: kept below 2**63
MAX_SEED = 2**63  # a sample-mode row's seed: any non-negative int64


def camera_keys(policy: ChunkSampler) -> list[str]:
    """A frozen encoder's cameras, or the observation keys a sampler declares beyond its state and prompt."""
    encoder = getattr(policy, "encoder", None)  # duck-typed policies (scripted ones) may have none
    if encoder is not None:
        return list(encoder.camera_keys)
    dims = getattr(policy, "state_dims", None) or {}
    declared = getattr(policy, "observation_keys", None) or []
    return [k for k in declared if k not in dims and k != "instruction"]


def needs_prompt(policy: ChunkSampler) -> bool:
    """Whether the policy reads the instruction: a frozen VL encoder, or a sampler that declares it."""
    declared = getattr(policy, "observation_keys", None) or []
    return getattr(policy, "encoder", None) is not None or "instruction" in declared


def aliased(request: Mapping, expected: Collection[str]) -> dict:
    """A request whose state and camera keys are the simulator's raw keys (`robot0_eef_pos`,
    `agentview_image`, as clients sent them before env kinds declared features) under the canonical names
    the policy reads (`eef_pos`, `image.agentview`); a key sent under both names is refused."""
    out: dict = {}
    for key, value in request.items():
        name = canonical_name(key) if isinstance(key, str) and key not in expected else key
        name = name if name in expected else key
        if name in out:
            raise RequestError(f"observation {name!r} sent twice: as {name!r} and as its raw key {key!r}")
        out[name] = value
    return out


def _image(value, key: str) -> np.ndarray:
    """A camera image uint8 [H, W, 3] (or [1, H, W, 3]) as a batch of one, row 0 at the top."""
    if not isinstance(value, np.ndarray) or value.dtype != np.uint8:
        raise RequestError(f"image {key!r}: expected a uint8 array [H, W, 3], got {type(value).__name__}")
    value = value[0] if value.ndim == 4 and value.shape[0] == 1 else value
    if value.ndim != 3 or value.shape[2] != 3 or min(value.shape[:2]) < 8:
        raise RequestError(f"image {key!r}: shape {list(value.shape)}, expected [H, W, 3] with H, W >= 8")
    return value[None]


def _is_int(value) -> bool:
    """A real integer: not a bool, which Python counts as one."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


MODES = ("chunk", "strategy", "sample")


class RequestError(ValueError):
    """A request the server refuses; its message goes back to the client as a text frame."""


class Session:
    def __init__(
        self,
        policy: ChunkSampler,
        mode: str = "strategy",
        make_strategy: Callable[[], RolloutStrategy] | None = None,
        max_rows: int = 64,
        max_chunks: int = 4096,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"serve: mode must be one of {MODES}, got {mode!r}")
        if mode == "strategy" and make_strategy is None:
            raise ValueError("serve: mode=strategy needs a strategy")
        self.policy, self.mode = policy, mode
        self.max_rows, self.max_chunks = max_rows, max_chunks  # a sample-mode request's rows and B * N
        self.bounds = policy.action_bounds()  # what every reply is checked against (announced in metadata)
        self.strategy = make_strategy() if make_strategy and mode != "sample" else None
        self.info = SamplerInfo.of(policy) if mode == "sample" else None  # the reply's shape and spaces
        self.requests = 0
        self._new_episode(0)

    def _new_episode(self, seed: int) -> None:
        self.step, self.episode_seed, self.overlap = 0, int(seed), 0
        if self.strategy is not None:
            self.strategy.start(1)
            self.strategy.reset_env(0, 0, self.episode_seed)

    # checks ------------------------------------------------------------------------------------------
    def observation(self, request: Mapping) -> dict[str, np.ndarray]:
        """The state arrays as a batch of one, or a RequestError naming the key and what was expected."""
        if not isinstance(request, Mapping):
            raise RequestError(f"a request must be a map of observation keys, got {type(request).__name__}")
        expected = self.policy.state_dims
        cameras = camera_keys(self.policy)
        request = aliased(request, {*expected, *cameras})
        self._check_keys(request, [*expected, *cameras], CONTROLS)
        obs: dict = {key: _image(request[key], key) for key in cameras}
        if needs_prompt(self.policy):  # language-conditioned: openpi's `prompt` is our instruction
            obs["instruction"] = [_prompt(request.get("instruction", request.get("prompt")))]
        for key, dim in expected.items():
            value = request[key]
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
                raise RequestError(f"observation {key!r}: expected a numeric array of shape [{dim}]")
            value = value.reshape(-1) if value.ndim == 2 and value.shape[0] == 1 else value
            if value.ndim != 1 or value.shape[0] != dim:  # exactly: a narrower state is never padded here
                raise RequestError(f"observation {key!r}: shape {list(value.shape)}, expected [{dim}]")
            obs[key] = _finite32(value, key)[None]
        return obs

    @staticmethod
    def _check_keys(request: Mapping, wanted: list[str], controls: tuple[str, ...]) -> None:
        """Every wanted key present, nothing else beyond the mode's controls and `instruction`."""
        missing = sorted(k for k in wanted if k not in request)
        extra = sorted(
            str(k) for k in request if k not in wanted and k not in controls and k != "instruction"
        )
        if missing or extra:
            raise RequestError(
                f"observation keys: missing {missing}, unexpected {extra}; expected {sorted(wanted)} "
                f"and optionally {[*controls, 'instruction']}"
            )

    def rows(self, request: Mapping) -> tuple[dict, int, list[int]]:
        """A sample-mode request's observation rows (batched as the policy takes them), N and the seeds."""
        if not isinstance(request, Mapping):
            raise RequestError(f"a request must be a map of observation keys, got {type(request).__name__}")
        expected = self.policy.state_dims
        cameras = camera_keys(self.policy)
        request = aliased(request, {*expected, *cameras})
        self._check_keys(request, [*expected, *cameras, "num_samples", "seeds"], SAMPLE_CONTROLS)
        seeds = _seeds(request["seeds"], self.max_rows)
        rows = len(seeds)
        num_samples = request["num_samples"]
        if not _is_int(num_samples) or not 1 <= num_samples <= MAX_SAMPLES:
            raise RequestError(f"num_samples must be an integer in [1, {MAX_SAMPLES}], got {num_samples!r}")
        if rows * int(num_samples) > self.max_chunks:
            raise RequestError(
                f"{rows} rows x {num_samples} samples = {rows * num_samples} chunks, at most {self.max_chunks} "
                "a request: send fewer rows per request"
            )
        obs: dict = {key: _images(request[key], key, rows) for key in cameras}
        if needs_prompt(self.policy):
            obs["instruction"] = _prompts(request.get("instruction", request.get("prompt")), rows)
        for key, dim in expected.items():
            value = request[key]
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
                raise RequestError(f"observation {key!r}: expected a numeric array of shape [{rows}, {dim}]")
            if value.shape != (rows, dim):  # exactly: one row per seed, never padded
                raise RequestError(
                    f"observation {key!r}: shape {list(value.shape)}, expected [{rows}, {dim}]"
                )
            obs[key] = _finite32(value, key)
        return obs, int(num_samples), seeds

    def _controls(self, request: Mapping) -> None:
        reset = request.get("reset", False)
        if not isinstance(reset, bool | np.bool_):
            raise RequestError(f"reset must be true or false, got {reset!r} ({type(reset).__name__})")
        if reset:
            seed = request.get("episode_seed", 0)
            if not _is_int(seed) or not 0 <= seed < MAX_EPISODE_SEED:
                raise RequestError(f"episode_seed must be an integer in [0, 2**40), got {seed!r}")
            self._new_episode(int(seed))
        if "delay" in request:
            delay = request["delay"]
            if not _is_int(delay) or not 0 <= delay < self.policy.horizon:
                raise RequestError(f"delay must be an integer in [0, {self.policy.horizon}), got {delay!r}")
            if self.strategy is not None:
                self.strategy.delay = int(delay)

    def checked(self, actions: np.ndarray) -> np.ndarray:
        """`actions` if every one is finite and inside the announced bounds; else an error frame instead:
        a robot is never sent NaN, nor an action far beyond anything it was trained on."""
        if not np.all(np.isfinite(actions)):
            raise RequestError("the policy produced non-finite actions for this observation; none were sent")
        low, high = self.bounds
        outside = (actions < low) | (actions > high)
        if outside.any():
            step, dim = (int(i) for i in np.argwhere(outside)[0])
            raise RequestError(
                f"the policy produced actions outside the announced bounds (action {step}, dim {dim}: "
                f"{actions[step, dim]:.4g} not in [{low[dim]:.4g}, {high[dim]:.4g}]); none were sent"
            )
        return actions

    def checked_chunks(self, chunks: np.ndarray, name: str = "raw") -> np.ndarray:
        """`chunks` [B, N, H, D] if every action of every chunk is finite and inside the announced bounds."""
        if not np.all(np.isfinite(chunks)):
            raise RequestError(f"the policy produced non-finite {name} chunks for these rows; none were sent")
        if name != "raw":
            return chunks
        low, high = self.bounds
        outside = (chunks < low) | (chunks > high)
        if outside.any():
            row, sample, step, dim = (int(i) for i in np.argwhere(outside)[0])
            raise RequestError(
                f"the policy produced actions outside the announced bounds (row {row}, sample {sample}, "
                f"action {step}, dim {dim}: {chunks[row, sample, step, dim]:.4g} not in "
                f"[{low[dim]:.4g}, {high[dim]:.4g}]); none were sent"
            )
        return chunks

    # the reply -----------------------------------------------------------------------------------------
    def handle(self, request: Mapping) -> dict:
        if self.mode == "sample":
            return self._sample(request)
        obs = self.observation(request)
        self._controls(request)
        start = time.perf_counter()
        if self.mode == "chunk":
            seed = [self.episode_seed * 1_000_003 + self.requests]
            actions = self.policy.sample_chunks(obs, 1, seeds=seed).raw[0, 0].numpy()
            record = None
        else:
            actions, record = self._execute(obs)
        self.requests += 1
        actions = self.checked(np.asarray(actions, dtype=np.float32))
        return {
            "actions": actions,
            "step": self.step,
            "overlap": self.overlap,
            "record": record,
            "server_timing": {"infer_ms": (time.perf_counter() - start) * 1000},
        }

    def _sample(self, request: Mapping) -> dict:
        """N chunks per row, each row's from its own seed, checked, in the policy's normalized space too."""
        obs, num_samples, seeds = self.rows(request)
        start = time.perf_counter()
        samples = self.policy.sample_chunks(obs, num_samples, seeds=seeds)
        infer_ms = (time.perf_counter() - start) * 1000
        self.requests += 1
        info = self.info
        shape = (len(seeds), num_samples, info.horizon, info.action_dim)
        reply = {}
        for name in ("raw", "normalized") if info.normalized_output else ("raw",):
            chunks = np.asarray(getattr(samples, name).detach().cpu(), dtype=np.float32)
            if chunks.shape != shape:
                raise RuntimeError(
                    f"the policy returned {name} chunks {list(chunks.shape)}, expected {list(shape)}"
                )
            reply[name] = self.checked_chunks(chunks, name)
        return {**reply, "server_timing": {"infer_ms": infer_ms}}

    def _execute(self, obs: dict) -> tuple[np.ndarray, dict]:
        """Step the strategy from this observation until it is due to replan again; with a delay, leave out
        the overlap the previous reply already carried and append the new one (the queue's tail)."""
        strategy = self.strategy
        actions = [strategy.act(self.policy, obs, [0], [self.step])[0]]
        self.step += 1
        queued = isinstance(strategy, ChunkQueueStrategy)
        while queued and not strategy._due(0) and len(actions) < self.policy.horizon + self.overlap:
            actions.append(strategy.act(self.policy, obs, [0], [self.step])[0])
            self.step += 1
        fresh = actions[self.overlap :]  # the previous reply's overlap was these actions' start
        tail = list(strategy.queues[0]) if queued and strategy.delay else []
        self.overlap = len(tail)
        actions = fresh + tail or actions[-1:]
        last = strategy.records[-1] if strategy.records else None
        strategy.records.clear()  # one record per reply: memory stays bounded over any number of requests
        record = None
        if last is not None:
            record = {
                "replan": last.inference,
                "step": last.step,
                "chunk_size": last.chunk_size,
                "samples": last.num_samples,
                "ms": last.ms,
                **{k: v for k, v in last.extra.items() if isinstance(v, int | float | str | list)},
            }
        return np.stack(actions), record


def _finite32(value: np.ndarray, key: str) -> np.ndarray:
    """`value` as float32, or a RequestError when it holds NaN, infinity or values beyond float32."""
    with np.errstate(over="ignore"):
        value = value.astype(np.float32)  # checked after the cast: 1e300 is finite as float64 only
    if not np.all(np.isfinite(value)):
        raise RequestError(f"observation {key!r}: holds NaN or infinity, or values beyond float32")
    return value


def _prompt(text) -> str:
    """One instruction: a non-empty string of at most MAX_PROMPT_CHARS characters."""
    if not isinstance(text, str) or not text.strip():
        raise RequestError("this policy is language-conditioned: send the instruction as `prompt` (str)")
    if len(text) > MAX_PROMPT_CHARS:
        raise RequestError(f"prompt: {len(text)} characters, at most {MAX_PROMPT_CHARS}")
    return text


def _prompts(value, rows: int) -> list[str]:
    """A sample request's instructions: one string for every row, or a list of `rows` strings."""
    if isinstance(value, str):
        return [_prompt(value)] * rows
    if not isinstance(value, list | tuple) or len(value) != rows:
        raise RequestError(
            f"prompt: one string, or a list of {rows} strings (one a row), got {type(value).__name__}"
        )
    return [_prompt(text) for text in value]


def _images(value, key: str, rows: int) -> np.ndarray:
    """A sample request's camera rows uint8 [rows, H, W, 3], row 0 of each image at the top."""
    if not isinstance(value, np.ndarray) or value.dtype != np.uint8:
        raise RequestError(
            f"image {key!r}: expected a uint8 array [{rows}, H, W, 3], got {type(value).__name__}"
        )
    if value.ndim != 4 or value.shape[0] != rows or value.shape[3] != 3 or min(value.shape[1:3]) < 8:
        raise RequestError(
            f"image {key!r}: shape {list(value.shape)}, expected [{rows}, H, W, 3] with H, W >= 8"
        )
    return value


def _seeds(value, max_rows: int) -> list[int]:
    """A sample request's per-row seeds: 1 to `max_rows` integers in [0, 2**63)."""
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iu":
        value = value.tolist()
    if not isinstance(value, list | tuple) or not 1 <= len(value) <= max_rows:
        raise RequestError(f"seeds must be a list of 1 to {max_rows} integers (one a row), got {value!r:.80}")
    bad = [s for s in value if not _is_int(s) or not 0 <= s < MAX_SEED]
    if bad:
        raise RequestError(f"seeds must be integers in [0, 2**63), got {bad[0]!r}")
    return [int(s) for s in value]
