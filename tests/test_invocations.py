"""invocations.json keeps the invocations a report's wall time sums, killed ones included."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from vla.scheduler import save_timing
from vla.utils.invocations import InvocationRecord, read_invocations, recorded_invocation

REPO = Path(__file__).resolve().parents[1]


class Clock:
    def __init__(self, now: float) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_a_record_is_written_at_the_start_and_kept_current_beside_other_invocations(tmp_path: Path) -> None:
    log = tmp_path / "invocations.json"
    log.write_text(json.dumps([{"command": "earlier", "started": 1.0, "seconds": 30}]))
    clock_a, clock_b = Clock(1000.0), Clock(1010.0)
    a = InvocationRecord(log, "python scripts/benchmark.py grid=x", clock_a, clock_a)
    a.start()
    assert read_invocations(log)[-1] == {"command": a.command, "started": 1000.0, "seconds": 0}
    b = InvocationRecord(
        log, "python scripts/benchmark.py grid=x", clock_b, clock_b
    )  # the same command beside it
    b.start()
    clock_a.now, clock_b.now = 1125.4, 1050.0
    a.beat()
    b.beat()
    assert read_invocations(log) == [
        {"command": "earlier", "started": 1.0, "seconds": 30},
        {"command": a.command, "started": 1000.0, "seconds": 125},
        {"command": b.command, "started": 1010.0, "seconds": 40},
    ]
    log.write_text("[]")  # someone emptied the file: the next beat restores this invocation's entry
    clock_a.now = 1200.0
    a.beat()
    assert read_invocations(log) == [{"command": a.command, "started": 1000.0, "seconds": 200}]


def test_an_invocation_that_raises_is_recorded_to_its_end(tmp_path: Path) -> None:
    log = tmp_path / "meta" / "invocations.json"
    timer = Clock(50.0)
    with pytest.raises(KeyboardInterrupt), recorded_invocation(log, "cmd", every_s=3600, timer=timer):
        assert read_invocations(log)[0]["seconds"] == 0  # there before the body runs
        timer.now += 1.2  # the body's time, on the injected timer
        raise KeyboardInterrupt
    (entry,) = read_invocations(log)
    assert entry["command"] == "cmd" and entry["seconds"] >= 1


def test_a_killed_invocation_keeps_its_record_to_its_last_heartbeat(tmp_path: Path) -> None:
    log = tmp_path / "invocations.json"
    script = textwrap.dedent(
        f"""
        import time
        from pathlib import Path
        from vla.utils.invocations import recorded_invocation
        with recorded_invocation(Path({str(log)!r}), "killed job", every_s=0.2):
            time.sleep(600)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=REPO)
    try:
        deadline = time.monotonic() + 300  # a guard against a hang, not a speed goal
        while time.monotonic() < deadline:
            assert proc.poll() is None, f"the recording process ended early, rc {proc.returncode}"
            records = read_invocations(log) if log.exists() else []
            if records and records[0]["seconds"] >= 2:
                break
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)  # no finally, no handler runs
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    (entry,) = read_invocations(log)
    assert entry["command"] == "killed job" and entry["seconds"] >= 2


def test_a_log_that_is_not_a_list_is_named_and_left_as_it_is(tmp_path: Path) -> None:
    log = tmp_path / "invocations.json"
    for text, expected in (("{not json", "not valid JSON"), ('{"a": 1}', "expected a JSON list")):
        log.write_text(text)
        with pytest.raises(ValueError, match=expected) as err:
            InvocationRecord(log, "cmd").start()
        assert str(log) in str(err.value)
        assert log.read_text() == text


def test_each_finished_jobs_seconds_are_saved_at_once(tmp_path: Path) -> None:
    save_timing(tmp_path, "train_seed0", 12.5)
    save_timing(tmp_path, "eval_seed0", 3.0)
    assert json.loads((tmp_path / "timings.json").read_text()) == {"train_seed0": 12.5, "eval_seed0": 3.0}


def test_a_failed_write_is_retried_and_never_hides_the_bodys_own_error(tmp_path: Path, monkeypatch) -> None:
    log = tmp_path / "invocations.json"
    real_beat, calls, third = InvocationRecord.beat, [], threading.Event()

    def flaky_beat(self) -> None:
        calls.append(1)
        if len(calls) == 1:
            raise OSError("disk full")
        real_beat(self)
        if len(calls) >= 3:
            third.set()

    monkeypatch.setattr(InvocationRecord, "beat", flaky_beat)
    with (
        pytest.warns(UserWarning, match="record not updated .*disk full"),
        recorded_invocation(log, "c", 0.05),
    ):
        assert third.wait(timeout=120), "the heartbeat stopped after the failed write"  # a hang guard
    assert len(calls) >= 3 and read_invocations(log)[0]["command"] == "c"  # beating again after the failure

    def failing_beat(self) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(InvocationRecord, "beat", failing_beat)
    with (
        pytest.warns(UserWarning, match="end not recorded"),
        pytest.raises(KeyboardInterrupt),
        recorded_invocation(tmp_path / "other.json", "c", every_s=3600),
    ):
        raise KeyboardInterrupt  # the body's exception, not the OSError, reaches the caller
    with pytest.raises(OSError, match="disk gone"), recorded_invocation(tmp_path / "third.json", "c", 3600):
        pass  # a body that succeeded: the failed last write is an error of its own
    with pytest.raises(RuntimeError, match="before start"):
        real_beat(InvocationRecord(log, "never started"))


def test_invocations_side_by_side_keep_each_others_entries(tmp_path: Path) -> None:
    """Four processes append 40 records each at the same moment: without the lock, read-modify-writes
    that overlap drop each other's entries."""
    log, go = tmp_path / "invocations.json", tmp_path / "go"
    script = textwrap.dedent(
        f"""
        import sys, time
        from pathlib import Path
        from vla.utils.invocations import InvocationRecord
        Path({str(tmp_path)!r}, "ready" + sys.argv[1]).touch()
        while not Path({str(go)!r}).exists():
            time.sleep(0.01)
        for k in range(40):
            InvocationRecord(Path({str(log)!r}), f"writer {{sys.argv[1]}} {{k}}").start()
        """
    )
    procs = [subprocess.Popen([sys.executable, "-c", script, str(i)], cwd=REPO) for i in range(4)]
    deadline = time.monotonic() + 300  # a guard against a hang, not a speed goal
    while len(list(tmp_path.glob("ready*"))) < 4 and time.monotonic() < deadline:
        assert all(p.poll() is None for p in procs), "a writer ended before it was ready"
        time.sleep(0.05)
    go.touch()
    assert [p.wait(timeout=300) for p in procs] == [0] * 4
    found = sorted(r["command"] for r in read_invocations(log))
    assert found == sorted(f"writer {i} {k}" for i in range(4) for k in range(40))
