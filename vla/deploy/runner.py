"""The robot side of a served policy: actions executed from a queue at a fixed control rate while the next
inference runs in a background thread, and the delay *measured*, not assumed: the control steps that
passed between sending an observation and receiving its reply. The measured delay goes back to the
server with the next request (`delay`, which RTC and AAC's delay-aware queue use) and into each
replan's record.

The queue follows the server's replies (vla.deploy.session): a reply's last `overlap` actions are
executed while the next request is in flight; the next request is sent when the robot reaches them. A
reply that arrives later than its overlap lasts leaves the robot held for those steps (counted as
`starved`; the controller's hold command, never the last delta again), and the new actions that those
steps should have executed are skipped.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from vla.envs.features import canonical_obs


@dataclass
class ReplanLog:
    step: int  # control step at which the observation was sent
    delay: int  # control steps that passed until its reply arrived
    actions: int  # actions the reply carried
    starved: int  # steps the robot held its last action waiting for it
    overlap: int  # actions it had queued to execute during that wait
    latency_ms: float
    record: dict | None = None


@dataclass
class EpisodeLog:
    seed: int
    success: bool
    steps: int
    replans: list[ReplanLog] = field(default_factory=list)

    @property
    def delays(self) -> list[int]:
        return [r.delay for r in self.replans]


class InferenceTimeout(RuntimeError):
    """No reply within the request timeout: the episode ends with the robot held."""


class UnsafeReply(RuntimeError):
    """A reply whose actions are not finite, not [n, D], or outside the announced bounds: none is executed,
    and the episode ends with the robot held."""


Bounds = tuple[np.ndarray, np.ndarray]


def bounds_from_metadata(metadata: dict) -> Bounds | None:
    """The `action_bounds` a vla server announces (low, high), or None where a server announces none."""
    announced = metadata.get("action_bounds")
    if announced is None:
        return None
    try:
        low, high = (np.asarray(announced[k], dtype=np.float64) for k in ("low", "high"))
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"server metadata: action_bounds must hold 'low' and 'high' lists ({err})") from None
    if low.ndim != 1 or low.shape != high.shape or not np.all(low <= high):
        raise ValueError(
            f"server metadata: action_bounds low {low.tolist()} / high {high.tolist()} are not a range"
        )
    return low, high


def hold_command(last: np.ndarray, controller: str) -> np.ndarray:
    """What keeps the robot where it is: zero motion for a delta controller (re-sending a delta would keep
    moving it), the last target for an absolute one; the gripper (last entry) as last commanded."""
    if controller == "absolute":
        return np.array(last, dtype=np.float64)
    hold = np.zeros(len(last))
    hold[-1] = last[-1]
    return hold


class AsyncRunner:
    """Drive `env` (reset(seed) -> obs; step(action) -> obs, reward, done, info) from `infer(obs) -> reply`
    (an openpi client's `infer`, or a Session's `handle`) at `control_hz` (0: as fast as the env steps, the
    delay then counts env steps taken during inference).

    It fails safe. Every reply is checked before any of its actions reaches the env: finite, [n, D], and
    inside `action_bounds` (low, high: what the server announces, `bounds_from_metadata`; None checks
    finiteness only). Every request, the first included, has `request_timeout_s`. Every way out of an
    episode other than its end (an unsafe or failed reply, a timeout at any rate, Ctrl-C) sends the hold
    command first (`hold_command`, from `controller`), then raises.

    `clock`, `sleep` and `launch` (run a call in the background, returning a future) are injectable, so
    tests are exact on any machine: a fake clock that `sleep` advances, and a future that completes at a
    chosen time."""

    POLL_S = 0.001  # how often a blocked wait looks at its reply (and the clock)

    def __init__(
        self,
        infer: Callable[[dict], dict],
        state_keys: list[str],
        control_hz: float = 20.0,
        *,
        controller: str = "delta",
        request_timeout_s: float = 5.0,
        action_bounds: Bounds | None = None,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        launch: Callable[[Callable[[], dict]], Future] | None = None,
        camera_keys: Sequence[str] = (),
        prompt: str | None = None,
    ) -> None:
        if control_hz < 0:
            raise ValueError(f"control_hz must be >= 0, got {control_hz}")
        if controller not in ("delta", "absolute"):
            raise ValueError(f"controller must be 'delta' or 'absolute', got {controller!r}")
        if request_timeout_s <= 0:
            raise ValueError(f"request_timeout_s must be > 0, got {request_timeout_s}")
        self.infer, self.state_keys, self.control_hz = infer, list(state_keys), control_hz
        self.camera_keys, self.prompt = list(camera_keys), prompt  # a pixel / language policy's inputs
        self.controller, self.timeout = controller, request_timeout_s
        self.bounds = action_bounds
        self.clock, self.sleep = clock, sleep
        self._pool = (
            None if launch is not None else ThreadPoolExecutor(1, thread_name_prefix="vla-infer-client")
        )
        self.launch = launch or (lambda call: self._pool.submit(call))

    def _request(self, obs: dict, extra: dict) -> dict:
        obs = {**obs, **canonical_obs(obs)}  # the env's raw keys, and the canonical names servers announce
        request = {k: np.asarray(obs[k], dtype=np.float32) for k in self.state_keys}
        request.update({k: np.asarray(obs[k], dtype=np.uint8) for k in self.camera_keys})  # [H, W, 3]
        if self.prompt is not None:
            request["prompt"] = self.prompt
        return {**request, **extra}

    def run_episode(self, env, seed: int, max_steps: int) -> EpisodeLog:
        obs = env.reset(seed)
        log = EpisodeLog(seed, False, 0)
        held = _Executed()
        try:
            self._run(env, obs, log, held, max_steps)
        except BaseException:
            if held.last is not None:  # the robot moved this episode: hold it before anything else
                env.step(hold_command(held.last, self.controller))
            raise
        return log

    def _run(self, env, obs: dict, log: EpisodeLog, held: _Executed, max_steps: int) -> None:
        first = self._start(self._request(obs, {"reset": True, "episode_seed": log.seed}), 0)
        self._wait(first)  # the first reply: nothing to execute meanwhile
        reply = self._reply(first)
        queue: deque = deque(reply["actions"])
        overlap, measured = int(reply.get("overlap", 0)), 0
        log.replans.append(ReplanLog(0, 0, len(reply["actions"]), 0, 0, first["ms"], reply.get("record")))
        pending: dict | None = None
        period = 1.0 / self.control_hz if self.control_hz else 0.0
        next_tick = self.clock()
        for step in range(max_steps):
            if pending is None and len(queue) <= overlap:
                pending = self._start(self._request(obs, {"delay": measured}), step)
            if pending is not None and not queue and not period:
                self._wait(pending)  # as fast as possible: nothing to count the wait in, so block
            if pending is not None and pending["future"].done():
                reply = self._reply(pending)
                measured = step - pending["step"]
                starved = max(0, measured - overlap)
                fresh = list(reply["actions"])[starved:]
                queue = deque([*list(queue), *fresh])
                log.replans.append(
                    ReplanLog(
                        pending["step"],
                        measured,
                        len(reply["actions"]),
                        starved,
                        overlap,
                        pending["ms"],
                        reply.get("record"),
                    )
                )
                overlap, pending = int(reply.get("overlap", 0)), None
            if pending is not None and not queue and self.clock() - pending["sent"] > self.timeout:
                raise InferenceTimeout(
                    f"no reply within {self.timeout:g} s to the observation sent at step {pending['step']}: "
                    f"the episode ends at step {step} with the robot held"
                )
            if queue:
                action = held.last = queue.popleft()
            else:  # nothing ready: hold (the last real command stays the one the hold is made from)
                action = hold_command(held.last, self.controller)
            obs, _, done, info = env.step(np.asarray(action, dtype=np.float64))
            log.steps = step + 1
            if info.get("success"):
                log.success = True
            if done:
                break
            if period:
                next_tick += period
                self.sleep(max(0.0, next_tick - self.clock()))
        if pending is not None:  # the episode is over: let the last request finish, its reply unused
            with contextlib.suppress(Exception):
                self._wait(pending)

    def _start(self, request: dict, step: int) -> dict:
        pending: dict = {"step": step, "sent": self.clock(), "ms": 0.0}

        def call() -> dict:
            start = self.clock()
            try:
                return self.infer(request)
            finally:
                pending["ms"] = (self.clock() - start) * 1000

        pending["future"] = self.launch(call)
        return pending

    def _wait(self, pending: dict) -> None:
        """Until the reply is in, or InferenceTimeout once `request_timeout_s` has passed since it was sent
        (measured on `clock`, so a fake clock's tests are exact)."""
        future = pending["future"]
        while not future.done():
            left = self.timeout - (self.clock() - pending["sent"])
            if left <= 0:
                raise InferenceTimeout(
                    f"no reply within {self.timeout:g} s to the observation sent at step {pending['step']}: "
                    "the episode ends with the robot held"
                )
            with contextlib.suppress(Exception):  # not done yet (a timeout), or failed (surfaced by _reply)
                future.result(timeout=0)  # a real future that is done by now returns at once
            if not future.done():
                self.sleep(min(left, self.POLL_S))

    def _reply(self, pending: dict) -> dict:
        try:
            reply = pending["future"].result()
        except Exception as err:
            raise RuntimeError(f"inference failed at step {pending['step']}: {err}") from err
        return self._checked(reply, pending["step"])

    def _checked(self, reply: dict, step: int) -> dict:
        """The reply, once every action in it is safe to execute; else UnsafeReply (none is executed)."""
        actions = reply.get("actions") if isinstance(reply, dict) else None
        where = f"the reply to the observation sent at step {step}"
        try:
            array = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise UnsafeReply(f"{where} has no numeric `actions`: none executed, the robot held") from None
        if array.ndim != 2 or array.shape[0] < 1:
            raise UnsafeReply(f"{where}: actions of shape {list(array.shape)}, expected [n >= 1, D]")
        if not np.all(np.isfinite(array)):
            raise UnsafeReply(f"{where} holds non-finite actions (NaN or inf): none executed, the robot held")
        if self.bounds is not None:
            low, high = self.bounds
            if array.shape[1] != len(low):
                raise UnsafeReply(f"{where}: actions {array.shape[1]} wide, the announced bounds {len(low)}")
            outside = (array < low) | (array > high)
            if outside.any():
                i, d = (int(k) for k in np.argwhere(outside)[0])
                raise UnsafeReply(
                    f"{where}: action {i} dim {d} is {array[i, d]:.4g}, outside the announced bounds "
                    f"[{low[d]:.4g}, {high[d]:.4g}]: none executed, the robot held"
                )
        return {**reply, "actions": list(array)}


@dataclass
class _Executed:
    """The last action the env executed this episode (None before the first): what a hold is made from."""

    last: np.ndarray | None = None
