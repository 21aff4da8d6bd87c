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

With a delay d > 0 (RTC, AAC's delay-aware queue), the last `overlap` = d actions of a reply are the ones
to execute while the next inference runs: the robot sends its next observation when it reaches them, and
the next reply starts after them (the strategy joins its new chunk there, as in the in-process rollouts).

Every reply's actions are checked before they leave: finite and inside the policy's `action_bounds` (the
training actions' range, widened by `vla.policy.ACTION_MARGIN`), which the server announces too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

import numpy as np

from vla.inference.base import ChunkQueueStrategy, RolloutStrategy
from vla.policy import FlowPolicy
from vla.utils.limits import MAX_PROMPT_CHARS

CONTROLS = ("reset", "episode_seed", "delay", "prompt")
MAX_EPISODE_SEED = 2**40  # chunk mode seeds request k with episode_seed * 1_000_003 + k: kept below 2**63


def camera_keys(policy: FlowPolicy) -> list[str]:
    encoder = getattr(policy, "encoder", None)  # duck-typed policies (scripted ones) may have none
    return list(encoder.camera_keys) if encoder is not None else []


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


MODES = ("chunk", "strategy")


class RequestError(ValueError):
    """A request the server refuses; its message goes back to the client as a text frame."""


class Session:
    def __init__(
        self,
        policy: FlowPolicy,
        mode: str = "strategy",
        make_strategy: Callable[[], RolloutStrategy] | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"serve: mode must be one of {MODES}, got {mode!r}")
        if mode == "strategy" and make_strategy is None:
            raise ValueError("serve: mode=strategy needs a strategy")
        self.policy, self.mode = policy, mode
        self.bounds = policy.action_bounds()  # what every reply is checked against (announced in metadata)
        self.strategy = make_strategy() if make_strategy else None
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
        wanted = [*expected, *cameras]
        missing = sorted(k for k in wanted if k not in request)
        extra = sorted(
            str(k) for k in request if k not in wanted and k not in CONTROLS and k != "instruction"
        )
        if missing or extra:
            raise RequestError(
                f"observation keys: missing {missing}, unexpected {extra}; expected {sorted(wanted)} "
                f"and optionally {[*CONTROLS, 'instruction']}"
            )
        obs: dict = {key: _image(request[key], key) for key in cameras}
        if (
            getattr(self.policy, "encoder", None) is not None
        ):  # language-conditioned: openpi's `prompt` is our instruction
            text = request.get("instruction", request.get("prompt"))
            if not isinstance(text, str) or not text.strip():
                raise RequestError(
                    "this policy is language-conditioned: send the instruction as `prompt` (str)"
                )
            if len(text) > MAX_PROMPT_CHARS:
                raise RequestError(f"prompt: {len(text)} characters, at most {MAX_PROMPT_CHARS}")
            obs["instruction"] = [text]
        for key, dim in expected.items():
            value = request[key]
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
                raise RequestError(f"observation {key!r}: expected a numeric array of shape [{dim}]")
            value = value.reshape(-1) if value.ndim == 2 and value.shape[0] == 1 else value
            if value.ndim != 1 or value.shape[0] != dim:  # exactly: a narrower state is never padded here
                raise RequestError(f"observation {key!r}: shape {list(value.shape)}, expected [{dim}]")
            with np.errstate(over="ignore"):
                value = value.astype(np.float32)  # checked after the cast: 1e300 is finite as float64 only
            if not np.all(np.isfinite(value)):
                raise RequestError(f"observation {key!r}: holds NaN or infinity, or values beyond float32")
            obs[key] = value[None]
        return obs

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

    # the reply -----------------------------------------------------------------------------------------
    def handle(self, request: Mapping) -> dict:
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
