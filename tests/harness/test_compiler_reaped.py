"""Kill -9 during a compile leaves no compiler running once the next build starts."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from soarbench.model.compiled import cached_library, compiler

SOURCE = b"double soarbench_test_thrice(double x) { return 3.0 * x; }\n"
FLAGS = ("-O2", "-fPIC", "-shared")


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux") or compiler() is None, reason="reads /proc; needs cc")
def test_a_compiler_left_by_kill_9_is_ended_by_the_next_build(tmp_path, monkeypatch):
    pid_file = tmp_path / "cc1.pid"
    fake_cc = tmp_path / "cc"
    # stands in for gcc: a driver that starts a long 'cc1' child, then waits for it
    fake_cc.write_text(f"#!/bin/sh\nsleep 600 &\necho $! > {pid_file}\nwait\n")
    fake_cc.chmod(fake_cc.stat().st_mode | stat.S_IEXEC)
    cache = tmp_path / "cache"
    code = ("import sys; from soarbench.model.compiled import cached_library;"
            f" cached_library({SOURCE!r}, 'thrice', {FLAGS!r}, sys.argv[1])")
    child = subprocess.Popen([sys.executable, "-c", code, str(fake_cc)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env=dict(os.environ, SOARBENCH_CACHE=str(cache)))
    deadline = time.monotonic() + 120
    while not (pid_file.exists() and pid_file.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    cc1 = int(pid_file.read_text())
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=60)
    time.sleep(0.3)
    assert _running(cc1), "the compiler should outlive a kill -9 of its parent (nothing can end it then)"
    try:
        monkeypatch.setenv("SOARBENCH_CACHE", str(cache))
        library = cached_library(b"int soarbench_test_one(void) { return 1; }\n", "one", FLAGS, compiler())
        assert library is not None and library.exists()
        deadline = time.monotonic() + 10
        while _running(cc1) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _running(cc1), "the next build left the killed process's compiler running"
        assert not list(cache.glob("build-*")), "the killed build's folder was left in the cache"
    finally:
        if _running(cc1):
            os.kill(cc1, signal.SIGKILL)
