"""``process_pool``: the pool behind the training seeds and the k sweep stops like every pool of soarbench.

Results, their order and the exceptions of the work are ``ProcessPoolExecutor``'s own; an interrupt
(Ctrl-C, or SIGTERM raised as KeyboardInterrupt by the CLI) kills every worker's process group at
once instead of waiting for the work to finish.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from soarbench.harness.executors import process_pool

REPO = Path(__file__).resolve().parents[2]


def square(value: int) -> int:
    return value * value


def refuse(value: int) -> int:
    raise ValueError(f"no {value}")


def sleep_long(pid_file: str) -> int:
    """Say where the worker is (pid, process group), then work for far longer than any test waits."""
    Path(pid_file).write_text(f"{os.getpid()} {os.getpgid(0)}")
    time.sleep(120)
    return 0


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def wait_for(path: Path, seconds: float = 60.0) -> str:
    until = time.monotonic() + seconds
    while time.monotonic() < until:
        if path.exists() and path.read_text():
            return path.read_text()
        time.sleep(0.05)
    raise AssertionError(f"{path} was never written")


def test_results_come_in_order_and_exceptions_are_the_works_own():
    with process_pool(2) as pool:
        assert list(pool.map(square, range(6))) == [0, 1, 4, 9, 16, 25]
        with pytest.raises(ValueError, match="no 3"):
            pool.submit(refuse, 3).result()


def test_an_interrupt_kills_the_workers_at_once(tmp_path):
    pid_file = tmp_path / "pid"
    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt), process_pool(1) as pool:
        pool.submit(sleep_long, str(pid_file))
        pid, group = map(int, wait_for(pid_file).split())
        raise KeyboardInterrupt
    assert time.monotonic() - started < 60  # not the 120 s of the work
    assert group == pid  # its own process group: killpg took whatever it had started along
    until = time.monotonic() + 10
    while alive(pid) and time.monotonic() < until:
        time.sleep(0.05)
    assert not alive(pid)


def test_sigterm_of_the_cli_stops_a_training_pool(tmp_path):
    """The CLI's SIGTERM handler (KeyboardInterrupt) ends a pool's work at once; the process exits."""
    pid_file = tmp_path / "pid"
    script = textwrap.dedent(f"""
        import signal, sys
        from soarbench.cli import _terminated
        from soarbench.harness.executors import process_pool
        from tests.harness.test_process_pool import sleep_long
        signal.signal(signal.SIGTERM, _terminated)
        try:
            with process_pool(2) as pool:
                pool.submit(sleep_long, {str(pid_file)!r}).result()
        except KeyboardInterrupt:
            sys.exit(130)
    """)
    process = subprocess.Popen([sys.executable, "-c", script], cwd=REPO, stderr=subprocess.PIPE, text=True)
    try:
        pid, _ = map(int, wait_for(pid_file).split())
        started = time.monotonic()
        process.terminate()
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert time.monotonic() - started < 30
    assert not alive(pid)
