"""A damaged compile cache is rebuilt, never loaded; an interrupted compile
leaves no compiler process and no build folder behind."""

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

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")
SOURCE = b"double soarbench_test_twice(double x) { return 2.0 * x; }\n"
FLAGS = ("-O2", "-fPIC", "-shared")


def _evaluates(library: Path) -> bool:
    """Load the library in another process (a damaged one may crash it) and call it."""
    code = ("import ctypes, sys; f = ctypes.CDLL(sys.argv[1]).soarbench_test_twice;"
            " f.restype = ctypes.c_double; f.argtypes = [ctypes.c_double]; sys.exit(0 if f(21.0) == 42.0 else 1)")
    return subprocess.run([sys.executable, "-c", code, str(library)], capture_output=True).returncode == 0


def _flip_bytes(path: Path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(b ^ 0xFF for b in data[middle:middle + 64])
    path.write_bytes(bytes(data))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])


@needs_cc
@pytest.mark.parametrize("damage", [_flip_bytes, _truncate], ids=["corrupted", "truncated"])
def test_a_damaged_cached_library_is_rebuilt_before_it_is_loaded(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("SOARBENCH_CACHE", str(tmp_path))
    library = cached_library(SOURCE, "twice", FLAGS, compiler())
    assert library is not None and _evaluates(library)
    original = library.read_bytes()
    damage(library)
    again = cached_library(SOURCE, "twice", FLAGS, compiler())
    assert again == library
    assert library.read_bytes() == original and _evaluates(library)  # the same build again, not the damaged file


@needs_cc
def test_a_library_without_a_record_of_its_build_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("SOARBENCH_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("SOARBENCH_STATE", str(tmp_path / "state"))
    library = cached_library(SOURCE, "twice", FLAGS, compiler())
    size = library.stat().st_size
    for record in (tmp_path / "state").rglob("*.sha256"):
        record.unlink()  # as a cache from before the records
    _truncate(library)
    monkeypatch.setattr("soarbench.model.compiled._known", {})  # a fresh process's memory
    assert cached_library(SOURCE, "twice", FLAGS, compiler()) == library
    assert library.stat().st_size == size and _evaluates(library)


@needs_cc
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_during_a_compile_ends_the_compiler_and_its_children_and_cleans_up(tmp_path):
    """gcc is a driver: killing it alone left cc1 running under PID 1 and the build folder in the cache."""
    pid_file = tmp_path / "cc1.pid"
    fake_cc = tmp_path / "cc"
    # stands in for gcc: starts a long 'cc1' child, then waits for it
    fake_cc.write_text(f"#!/bin/sh\nsleep 600 &\necho $! > {pid_file}\nwait\n")
    fake_cc.chmod(fake_cc.stat().st_mode | stat.S_IEXEC)
    cache = tmp_path / "cache"
    code = ("import signal, sys; from soarbench.cli import _terminated;"
            " signal.signal(signal.SIGTERM, _terminated);"
            " from soarbench.model.compiled import cached_library;"
            f" cached_library({SOURCE!r}, 'twice', {FLAGS!r}, sys.argv[1])")
    child = subprocess.Popen([sys.executable, "-c", code, str(fake_cc)], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, env=dict(os.environ, SOARBENCH_CACHE=str(cache)))
    deadline = time.monotonic() + 120
    while not (pid_file.exists() and pid_file.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    cc1 = int(pid_file.read_text())
    child.send_signal(signal.SIGTERM)
    child.wait(timeout=60)
    time.sleep(0.5)
    alive = Path(f"/proc/{cc1}").exists() and "Z" not in Path(f"/proc/{cc1}/stat").read_text().split()[2]
    assert not alive, "the compiler's child is still running"
    assert not list(cache.glob("build-*")), "the build folder was left in the cache"
