"""Batches of envs: in this process, or one spawned worker process per env.

Workers are spawned, never forked (forking after GL or CUDA init breaks both). A worker that
crashes or does not answer within `timeout_s` ends its current episode with `info["error"]`
(done=True) and is restarted; the other envs go on. That is an infrastructure fault, not a policy
failure: `vla.eval.rollout.RolloutRunner` re-runs such an episode from its seed on the fresh worker.
A worker that fails to start is started again, up to `start_retries` times. A worker is sent its
config as a plain dict (`EnvConfig.to_dict()`) and builds the env its kind makes. Every vector exposes
the task's `instruction`, as its envs state it.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Sequence
from typing import Any

import numpy as np

from vla.envs.config import EnvConfig, env_config
from vla.envs.make import make_env

StepResult = tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]


class InProcessEnvs:
    """The simplest vector: envs stepped one after another in this process."""

    def __init__(self, cfg: EnvConfig, num_envs: int) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.cfg = env_config(cfg)
        self.envs = [make_env(self.cfg) for _ in range(num_envs)]

    @property
    def num_envs(self) -> int:
        return len(self.envs)

    @property
    def instruction(self) -> str:
        return self.envs[0].instruction

    def reset(self, index: int, seed: int) -> dict[str, np.ndarray]:
        return self.envs[index].reset(seed)

    def step(self, indices: Sequence[int], actions: np.ndarray) -> list[StepResult]:
        return [self.envs[i].step(a) for i, a in zip(indices, actions, strict=True)]

    def call(self, index: int, method: str, *args) -> Any:
        return getattr(self.envs[index], method)(*args)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _worker(cfg: dict, conn) -> None:
    try:
        env = make_env(cfg)
        conn.send(("ready", env.instruction))
    except Exception:  # report why the env could not be made
        conn.send(("error", traceback.format_exc()))
        return
    while True:
        try:
            cmd, args = conn.recv()
        except EOFError:
            return
        if cmd == "close":
            env.close()
            return
        try:
            if cmd == "reset":
                conn.send(("ok", env.reset(*args)))
            elif cmd == "step":
                conn.send(("ok", env.step(*args)))
            else:
                conn.send(("ok", getattr(env, cmd)(*args)))
        except Exception:
            conn.send(("error", traceback.format_exc()))


class WorkerError(RuntimeError):
    pass


class SubprocEnvs:
    """One env per spawned process, stepped in parallel."""

    def __init__(
        self,
        cfg: EnvConfig,
        num_envs: int,
        timeout_s: float = 120.0,
        start_timeout_s: float = 300.0,
        start_retries: int = 2,
    ) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.cfg, self.timeout_s, self.start_timeout_s = env_config(cfg), timeout_s, start_timeout_s
        self.instruction: str | None = None  # the task's, as each worker states it when ready
        self.start_retries = start_retries
        self.ctx = mp.get_context("spawn")
        self.procs: list = [None] * num_envs
        self.conns: list = [None] * num_envs
        self.restarts = 0  # workers replaced after a crash or hang
        self.failed_starts = 0  # start-ups that had to be tried again
        try:
            for i in range(num_envs):  # all start in parallel; each is then awaited (and retried) in turn
                self._launch(i)
            for i in range(num_envs):
                self._await_ready(i)
        except BaseException:
            self.close()
            raise

    @property
    def num_envs(self) -> int:
        return len(self.procs)

    def _launch(self, i: int) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker, args=(self.cfg.to_dict(), child), daemon=True)
        proc.start()
        child.close()
        self.procs[i], self.conns[i] = proc, parent

    def _await_ready(self, i: int) -> None:
        """Wait for worker i's env; a worker that dies or fails while starting is started again."""
        for attempt in range(self.start_retries + 1):
            if attempt:
                self._stop(i)
                self.failed_starts += 1
                self._launch(i)
            status, payload = self._recv(i, self.start_timeout_s)
            if status == "ready":
                self.instruction = payload
                return
        raise WorkerError(
            f"env worker {i} failed to start {self.start_retries + 1} times; last error:\n{payload}"
        )

    def _stop(self, i: int) -> None:
        proc = self.procs[i]
        if proc.is_alive():
            proc.kill()
        proc.join(timeout=5)

    def _recv(self, i: int, timeout: float) -> tuple[str, Any]:
        conn = self.conns[i]
        try:
            if not conn.poll(timeout):
                return "error", f"env worker {i} did not answer within {timeout:.0f} s"
            return conn.recv()
        except (EOFError, OSError) as err:
            return "error", f"env worker {i} died ({err!r}, exit code {self.procs[i].exitcode})"

    def _restart(self, i: int) -> None:
        self._stop(i)
        self.restarts += 1
        self._launch(i)
        self._await_ready(i)

    def _request(self, i: int, cmd: str, args: tuple) -> tuple[str, Any]:
        try:
            self.conns[i].send((cmd, args))
        except (BrokenPipeError, OSError) as err:
            return "error", f"env worker {i} is gone ({err!r})"
        return "sent", None

    def reset(self, index: int, seed: int) -> dict[str, np.ndarray]:
        for _attempt in range(2):  # a reset that crashes gets one fresh worker
            status, payload = self._request(index, "reset", (seed,))
            if status == "sent":
                status, payload = self._recv(index, self.timeout_s)
            if status == "ok":
                return payload
            self._restart(index)
        raise WorkerError(f"env {index} could not reset with seed {seed}: {payload}")

    def step(self, indices: Sequence[int], actions: np.ndarray) -> list[StepResult]:
        sent = [self._request(i, "step", (np.asarray(a),)) for i, a in zip(indices, actions, strict=True)]
        results: list[StepResult] = []
        for i, (status, payload) in zip(indices, sent, strict=True):
            if status == "sent":
                status, payload = self._recv(i, self.timeout_s)
            if status == "ok":
                results.append(payload)
            else:  # the episode ends as a recorded error; the worker is replaced
                self._restart(i)
                results.append(({}, 0.0, True, {"success": False, "truncated": False, "error": str(payload)}))
        return results

    def call(self, index: int, method: str, *args) -> Any:
        status, payload = self._request(index, method, args)
        if status == "sent":
            status, payload = self._recv(index, self.timeout_s)
        if status != "ok":
            raise WorkerError(str(payload))
        return payload

    def close(self) -> None:
        for i, proc in enumerate(self.procs):
            if proc is None:
                continue
            with contextlib.suppress(BrokenPipeError, OSError):
                self.conns[i].send(("close", ()))
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()


def make_envs(cfg: EnvConfig, num_envs: int, subprocess: bool = False, timeout_s: float = 120.0):
    """`num_envs` envs, each in its own spawned worker process when `subprocess`, else in this process."""
    return SubprocEnvs(cfg, num_envs, timeout_s) if subprocess else InProcessEnvs(cfg, num_envs)
