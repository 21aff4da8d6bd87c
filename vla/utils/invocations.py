"""invocations.json: how long each invocation of a long job ran, for the report's wall time.

The record is written when the invocation starts and its `seconds` kept current by a heartbeat, because
the invocations that matter most are the ones killed without a chance to clean up (SIGKILL, a machine or a
session that ends): a record written only on exit would lose them, and the wall time with them.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

from vla.utils.io import atomic_path


def read_invocations(log: Path) -> list[dict]:
    """The records in `log` ([] when there is none yet); a file that is not a JSON list is an error that
    names it, never overwritten."""
    if not log.exists():
        return []
    try:
        records = json.loads(log.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{log}: not valid JSON ({err}); expected a list of invocation records") from err
    if not isinstance(records, list):
        raise ValueError(f"{log}: expected a JSON list of invocation records, got {type(records).__name__}")
    return records


class InvocationRecord:
    """One invocation's entry in `log`: appended by `start`, its seconds rewritten by `beat`. Each write
    re-reads the file under a lock, so invocations running side by side on one root keep each other's
    entries."""

    def __init__(
        self,
        log: Path,
        command: str,
        clock: Callable[[], float] = time.time,
        timer: Callable[[], float] = time.monotonic,
    ) -> None:
        # `clock` dates the start; `timer` measures the seconds, which a clock step must not skew
        self.log, self.command, self.clock, self.timer = Path(log), command, clock, timer
        self.started: float | None = None
        self._t0 = 0.0

    @contextlib.contextmanager
    def _locked(self) -> Iterator[list[dict]]:
        """The records, read and written back under a lock. The lock is a file of its own because the
        atomic rename that writes the log replaces the log's inode, and a lock on that would not hold."""
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log.with_name(f".{self.log.name}.lock"), "w") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX)
            except OSError as err:  # a file system without locks (Lustre mounted noflock): go on unlocked
                if err.errno not in (errno.ENOLCK, errno.ENOSYS, errno.EOPNOTSUPP):
                    raise
                warnings.warn(
                    f"{self.log}: no file lock here ({err}); invocations side by side may race", stacklevel=2
                )
            records = read_invocations(self.log)
            yield records
            with atomic_path(self.log) as tmp:
                tmp.write_text(json.dumps(records, indent=1))

    def _is_mine(self, record: dict) -> bool:
        return record.get("started") == self.started and record.get("command") == self.command

    def start(self) -> None:
        self.started, self._t0 = self.clock(), self.timer()
        with self._locked() as records:
            records.append({"command": self.command, "started": self.started, "seconds": 0})

    def beat(self) -> None:
        """Rewrite this invocation's seconds (restoring its entry if someone removed it)."""
        if self.started is None:
            raise RuntimeError("InvocationRecord.beat() before start()")
        seconds = round(self.timer() - self._t0)
        with self._locked() as records:
            mine = next((r for r in records if self._is_mine(r)), None)
            if mine is None:
                mine = {"command": self.command, "started": self.started}
                records.append(mine)
            mine["seconds"] = seconds


@contextlib.contextmanager
def recorded_invocation(
    log: Path,
    command: str,
    every_s: float = 60.0,
    clock: Callable[[], float] = time.time,
    timer: Callable[[], float] = time.monotonic,
) -> Iterator[InvocationRecord]:
    """Record the body's run in `log`, current to within `every_s` seconds whenever the process dies, and
    exact once the body ends (normally or by an exception, Ctrl-C included). A failed write of the record
    warns and is retried at the next beat; it never stops the body or hides the body's own exception."""
    record = InvocationRecord(log, command, clock, timer)
    record.start()
    stop = threading.Event()

    def heartbeat() -> None:
        while not stop.wait(every_s):
            try:
                record.beat()
            except Exception as err:
                warnings.warn(f"{log}: this invocation's record not updated ({err}); retrying", stacklevel=2)

    thread = threading.Thread(target=heartbeat, name="invocation-heartbeat", daemon=True)
    thread.start()

    def finish() -> None:
        stop.set()
        thread.join(timeout=30)
        record.beat()

    try:
        yield record
    except BaseException:
        try:
            finish()
        except Exception as err:
            warnings.warn(f"{log}: this invocation's end not recorded ({err})", stacklevel=2)
        raise
    finish()
