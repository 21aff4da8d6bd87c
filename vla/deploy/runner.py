"""The robot side of a served policy: actions executed from a queue at a fixed control rate while the next
inference runs in a background thread, and the delay *measured*, not assumed: the control steps that
passed between sending an observation and receiving its reply. The measured delay goes back to the
server with the next request (`delay`, which RTC and AAC's delay-aware queue use) and into each
replan's record.

The queue follows the server's replies (vla.deploy.session): a reply's last `overlap` actions are
executed while the next request is in flight; the next request is sent when the robot reaches them. A
reply that arrives later than its overlap lasts leaves the robot holding its last action for those steps
(counted as `starved`), and the new actions that those steps should have executed are skipped.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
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


class AsyncRunner:
    """Drive `env` (reset(seed) -> obs; step(action) -> obs, reward, done, info) from `infer(obs) -> reply`
    (an openpi client's `infer`, or a Session's `handle`) at `control_hz` (0: as fast as the env steps, the
    delay then counts env steps taken during inference)."""

    def __init__(
        self, infer: Callable[[dict], dict], state_keys: list[str], control_hz: float = 20.0
    ) -> None:
        if control_hz < 0:
            raise ValueError(f"control_hz must be >= 0, got {control_hz}")
        self.infer, self.state_keys, self.control_hz = infer, list(state_keys), control_hz

    def _request(self, obs: dict, extra: dict) -> dict:
        return {**{k: np.asarray(obs[k], dtype=np.float32) for k in self.state_keys}, **extra}

    def run_episode(self, env, seed: int, max_steps: int) -> EpisodeLog:
        obs = env.reset(seed)
        log = EpisodeLog(seed, False, 0)
        reply = self.infer(self._request(obs, {"reset": True, "episode_seed": seed}))  # the first: in sync
        queue: deque = deque(reply["actions"])
        overlap, measured, held = int(reply.get("overlap", 0)), 0, reply["actions"][0]
        log.replans.append(ReplanLog(0, 0, len(reply["actions"]), 0, 0, 0.0, reply.get("record")))
        pending: dict | None = None
        period = 1.0 / self.control_hz if self.control_hz else 0.0
        next_tick = time.perf_counter()
        for step in range(max_steps):
            if pending is None and len(queue) <= overlap:
                pending = self._start(self._request(obs, {"delay": measured}), step)
            if pending is not None and not queue and not period:
                pending["done"].wait()  # as fast as possible: nothing to count the wait in, so block
            if pending is not None and pending["done"].is_set():
                reply = pending["reply"]
                if isinstance(reply, BaseException):
                    raise RuntimeError(f"inference failed at step {pending['step']}: {reply}") from reply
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
            action = queue.popleft() if queue else held  # in real time, an empty queue holds the pose
            held = action
            obs, _, done, info = env.step(np.asarray(action, dtype=np.float64))
            log.steps = step + 1
            if info.get("success"):
                log.success = True
            if done:
                break
            if period:
                next_tick += period
                time.sleep(max(0.0, next_tick - time.perf_counter()))
        if pending is not None:
            pending["done"].wait()
        return log

    def _start(self, request: dict, step: int) -> dict:
        pending: dict = {"step": step, "done": threading.Event(), "reply": None, "ms": 0.0}

        def work() -> None:
            start = time.perf_counter()
            try:
                pending["reply"] = self.infer(request)
            except BaseException as err:  # surfaced on the control thread
                pending["reply"] = err
            pending["ms"] = (time.perf_counter() - start) * 1000
            pending["done"].set()

        threading.Thread(target=work, name="vla-infer-client", daemon=True).start()
        return pending
