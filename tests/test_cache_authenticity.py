"""The compile cache loads only libraries this machine's soarbench built (soarbench.model.compiled).

A library's sha256 is recorded outside the cache folder; a library planted in the cache with a matching
hash file of its own beside it is rebuilt in a fresh process, never loaded, and the legitimate cache
still loads without a rebuild. The controller host's read-only mode writes nothing to the cache or record.
"""

from __future__ import annotations

import hashlib
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.model import compiled
from soarbench.model.compiled import cached_library, compiler

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")
SOURCE = b"double soarbench_test_scale(double x) { return 2.0 * x; }\n"
PLANTED = b"double soarbench_test_scale(double x) { return 1000.0 * x; }\n"  # same symbol, other numbers
FLAGS = ("-O2", "-fPIC", "-shared")

# a fresh process: cached_library of SOURCE, then the library's answer for 21 (42 from the real one)
FRESH = ("import ctypes, sys; from soarbench.model.compiled import cached_library;"
         " path = cached_library(sys.argv[1].encode().decode('unicode_escape').encode(), 'scale',"
         " ('-O2', '-fPIC', '-shared'), sys.argv[2]);"
         " f = ctypes.CDLL(str(path)).soarbench_test_scale; f.restype = ctypes.c_double;"
         " f.argtypes = [ctypes.c_double]; print(path, f(21.0))")


@pytest.fixture
def places(tmp_path, monkeypatch):
    """A private cache and state folder (env for this process and the fresh ones), and a compiler that
    counts its runs."""
    cache, state = tmp_path / "cache", tmp_path / "state"
    monkeypatch.setenv("SOARBENCH_CACHE", str(cache))
    monkeypatch.setenv("SOARBENCH_STATE", str(state))
    monkeypatch.delenv(compiled.READ_ONLY_VARIABLE, raising=False)
    monkeypatch.setattr(compiled, "_known", {})
    log = tmp_path / "compiles.log"
    counting = tmp_path / "cc"
    counting.write_text(f"#!/bin/sh\necho run >> {log}\nexec {compiler()} \"$@\"\n")
    counting.chmod(counting.stat().st_mode | stat.S_IEXEC)
    return cache, state, str(counting), log


def _fresh(cc: str) -> tuple[Path, float]:
    """cached_library(SOURCE) in a fresh process: (the library's path, its answer for 21)."""
    escaped = SOURCE.decode().encode("unicode_escape").decode()
    out = subprocess.run([sys.executable, "-c", FRESH, escaped, cc], capture_output=True, text=True, check=True,
                         env=dict(os.environ)).stdout.split()
    return Path(out[0]), float(out[1])


def _build_planted(tmp_path: Path) -> bytes:
    c_file, so = tmp_path / "planted.c", tmp_path / "planted.so"
    c_file.write_bytes(PLANTED)
    subprocess.run([compiler(), *FLAGS, str(c_file), "-o", str(so)], check=True)
    return so.read_bytes()


def _compiles(log: Path) -> int:
    return len(log.read_text().split()) if log.exists() else 0


@needs_cc
def test_a_planted_library_with_a_matching_hash_file_is_rebuilt_not_loaded(places, tmp_path):
    cache, state, cc, log = places
    library, answer = _fresh(cc)
    assert answer == 42.0 and _compiles(log) == 1
    assert library.parent == cache and list(state.rglob(f"{library.name}.sha256"))  # the record: outside the cache
    # the attack: another library under the legitimate name, its own sha256 in a hash file beside it
    planted = _build_planted(tmp_path)
    library.write_bytes(planted)
    library.with_name(library.name + ".sha256").write_text(hashlib.sha256(planted).hexdigest() + "\n")
    again, answer = _fresh(cc)
    assert again == library and answer == 42.0  # rebuilt: the planted numbers never ran
    assert _compiles(log) == 2 and library.read_bytes() != planted


@needs_cc
def test_the_legitimate_cache_loads_in_a_fresh_process_without_a_rebuild(places):
    _, _, cc, log = places
    library, _ = _fresh(cc)
    before = library.stat()
    for _ in range(2):
        again, answer = _fresh(cc)
        assert again == library and answer == 42.0
    assert _compiles(log) == 1
    assert (library.stat().st_ino, library.stat().st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


@needs_cc
def test_a_library_without_a_record_is_rebuilt_once(places):
    _, state, cc, log = places
    library, _ = _fresh(cc)
    for record in state.rglob("*.sha256"):  # as a cache from before the records, or one copied in
        record.unlink()
    assert _fresh(cc) == (library, 42.0) and _compiles(log) == 2
    assert _fresh(cc) == (library, 42.0) and _compiles(log) == 2


@needs_cc
def test_a_rewritten_record_does_not_fool_the_process_that_checked_the_library(places, tmp_path):
    """Where a same-user process can write the record folder too (no Landlock), the library a process built
    or checked stays the one it loads: its own memory is checked first."""
    _, state, cc, log = places
    library = cached_library(SOURCE, "scale", FLAGS, cc)
    planted = _build_planted(tmp_path)
    library.write_bytes(planted)
    [record] = state.rglob(f"{library.name}.sha256")
    record.write_text(hashlib.sha256(planted).hexdigest() + "\n")
    assert cached_library(SOURCE, "scale", FLAGS, cc) == library
    assert library.read_bytes() != planted and _compiles(log) == 2


@needs_cc
def test_read_only_mode_loads_recorded_libraries_and_writes_nothing(places, monkeypatch):
    cache, state, cc, log = places
    monkeypatch.setenv(compiled.READ_ONLY_VARIABLE, "1")
    monkeypatch.setattr(compiled, "_private", {})
    private = cached_library(SOURCE, "scale", FLAGS, cc)  # nothing in the cache: built privately
    assert private is not None and not private.is_relative_to(cache)
    assert not cache.exists() and not state.exists()
    monkeypatch.delenv(compiled.READ_ONLY_VARIABLE)
    monkeypatch.setattr(compiled, "_known", {})
    library = cached_library(SOURCE, "scale", FLAGS, cc)  # the parent builds it into the cache
    written = sorted(p.name for p in [*cache.rglob("*"), *state.rglob("*")])
    monkeypatch.setenv(compiled.READ_ONLY_VARIABLE, "1")
    monkeypatch.setattr(compiled, "_known", {})
    assert cached_library(SOURCE, "scale", FLAGS, cc) == library  # recorded: loaded from the cache
    assert sorted(p.name for p in [*cache.rglob("*"), *state.rglob("*")]) == written
    assert _compiles(log) == 2
