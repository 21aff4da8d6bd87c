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
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field

import numpy as np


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

    `controller` says what holds the robot while no action is ready (`hold_command`); a request unanswered
    after `request_timeout_s` ends the episode (InferenceTimeout) with the robot held. `clock`, `sleep` and
    `launch` (run a call in the background, returning a future) are injectable, so tests are exact on any
    machine: a fake clock that `sleep` advances, and a future that completes at a chosen time."""

    def __init__(
        self,
        infer: Callable[[dict], dict],
        state_keys: list[str],
        control_hz: float = 20.0,
        *,
        controller: str = "delta",
        request_timeout_s: float = 5.0,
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
        self.clock, self.sleep = clock, sleep
        self._pool = (
            None if launch is not None else ThreadPoolExecutor(1, thread_name_prefix="vla-infer-client")
        )
        self.launch = launch or (lambda call: self._pool.submit(call))

    def _request(self, obs: dict, extra: dict) -> dict:
        request = {k: np.asarray(obs[k], dtype=np.float32) for k in self.state_keys}
        request.update({k: np.asarray(obs[k], dtype=np.uint8) for k in self.camera_keys})  # [H, W, 3]
        if self.prompt is not None:
            request["prompt"] = self.prompt
        return {**request, **extra}

    def run_episode(self, env, seed: int, max_steps: int) -> EpisodeLog:
        obs = env.reset(seed)
        log = EpisodeLog(seed, False, 0)
        reply = self.infer(self._request(obs, {"reset": True, "episode_seed": seed}))  # the first: in sync
        queue: deque = deque(reply["actions"])
        overlap, measured, last = int(reply.get("overlap", 0)), 0, reply["actions"][0]
        log.replans.append(ReplanLog(0, 0, len(reply["actions"]), 0, 0, 0.0, reply.get("record")))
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
                env.step(hold_command(last, self.controller))
                raise InferenceTimeout(
                    f"no reply within {self.timeout:g} s to the observation sent at step {pending['step']}: "
                    f"the episode ends at step {step} with the robot held"
                )
            if queue:
                action = last = queue.popleft()
            else:  # nothing ready: hold (the last real command stays the one the hold is made from)
                action = hold_command(last, self.controller)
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
                pending["future"].result(timeout=self.timeout)
        return log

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
        try:
            pending["future"].result(timeout=self.timeout)
        except FutureTimeout:
            raise InferenceTimeout(
                f"no reply within {self.timeout:g} s to the observation sent at step {pending['step']}"
            ) from None
        except Exception:  # surfaced by _reply
            pass

    @staticmethod
    def _reply(pending: dict) -> dict:
        try:
            return pending["future"].result()
        except Exception as err:
            raise RuntimeError(f"inference failed at step {pending['step']}: {err}") from err
