"""Compile CasADi Functions to native code, cached on disk.

CasADi generates C for a Function; gcc turns it into a shared library that ``casadi.external`` loads
back as a Function with the same signature and bit-identical results (the generated code performs the
same operations in the same order). This is what makes the batched simulator fast (README, Speed).

The cache folder is ``$SOARBENCH_CACHE`` or ``~/.cache/soarbench``; a library is named by the hash of
its C source and the compiler flags, so a model change can never load a stale library; a file lock
next to it makes concurrent processes build it once. Where no C compiler is found the Function is
returned as it is (CasADi's virtual machine: same numbers, slower).

Only a library that this machine's soarbench built is loaded: the sha256 of each library it builds is
recorded outside the cache folder, in ``$SOARBENCH_STATE/libraries/<name>.sha256`` (default
``~/.local/state/soarbench``; written atomically, before the library is moved into place), and kept in
memory by the process that built or first checked it. Before every load the library's sha256 must be
one recorded for its name (the process's memory first, else the record file); a library that does not
match (corrupted, truncated: once a SIGBUS or "handle!=nullptr" in every episode; planted by a
controller, with a hash file of its own beside it) or that has no record is rebuilt, never loaded.
The record's folder is outside the cache, so write access to the cache alone plants nothing; a
controller's host has write access to neither where the machine offers Landlock
(:mod:`soarbench.harness.host`). Where it does not, a process of the same user can write both, and
only the in-memory record (a library this process built or checked) is beyond its reach.

The controller host never writes here (``SOARBENCH_CACHE_READ_ONLY=1`` in its environment): it loads a
recorded library and builds a missing one into a private temporary folder, without a record.

The compiler is ended with all its processes (gcc's cc1 and as) when the compile is interrupted
(Ctrl-C, SIGTERM); a process killed with -9 mid-compile cannot end it, so its build folder records the
compiler's pid and start time and the next build ends that compiler (if it still runs) and removes the folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

try:
    import fcntl
except ImportError:  # not POSIX: processes may then compile the same library twice (harmless, slower)
    fcntl = None

log = logging.getLogger(__name__)

# -O2 without -ffast-math: fast-math could reorder floating-point sums and break bit-identity with the
# virtual machine (and NaN checks).
COMPILER_FLAGS = ("-O2", "-fPIC", "-shared")

_LOCK = threading.Lock()  # threads of one process build a library once


@contextlib.contextmanager
def _build_lock(library: Path):
    """Held while ``library`` is checked for and built: threads here, and other processes (the workers
    of a parallel run, pytest-xdist) wait for the first builder and load its file instead of
    compiling the same minutes-long source again."""
    with _LOCK, open(library.with_suffix(".lock"), "a") as handle:
        if fcntl is None:
            yield
            return
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def cache_dir() -> Path:
    root = os.environ.get("SOARBENCH_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "soarbench"


def state_dir() -> Path:
    """``$SOARBENCH_STATE``, else ``$XDG_STATE_HOME/soarbench``, else ``~/.local/state/soarbench`` [C]."""
    root = os.environ.get("SOARBENCH_STATE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "state") / "soarbench"


def record_dir() -> Path:
    """Where the sha256 of every library this machine built is recorded: outside the cache folder."""
    return state_dir() / "libraries"


READ_ONLY_VARIABLE = "SOARBENCH_CACHE_READ_ONLY"  # "1": load recorded libraries, write nothing (the host)
MAX_RECORDED_HASHES = 8  # builds kept per library name (gcc's output is deterministic: one, in practice)
_known: dict[str, frozenset[str]] = {}  # library file name -> the sha256s this process built or checked
_private: dict[str, Path] = {}  # read-only mode: library file name -> the private build of this process


def read_only() -> bool:
    return os.environ.get(READ_ONLY_VARIABLE) == "1"


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


NO_COMPILE_VARIABLE = "SOARBENCH_NO_COMPILE"  # set (to anything): every Function stays on CasADi's virtual machine


def compiling_disabled() -> bool:
    """Whether ``$SOARBENCH_NO_COMPILE`` asks that nothing be compiled to native code."""
    return bool(os.environ.get(NO_COMPILE_VARIABLE))


def compile_function(function: ca.Function) -> ca.Function:
    """The same Function as native code (cached), or ``function`` itself where no compiler exists."""
    cc = compiler()
    if cc is None or compiling_disabled():
        return function
    name = function.name()
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        generator.add(function)
        generator.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_bytes()
    library = cached_library(source, name, COMPILER_FLAGS, cc)
    return function if library is None else ca.external(name, str(library))


def cached_library(source: bytes, stem: str, flags: Sequence[str], cc: str) -> Path | None:
    """The shared library built from C ``source`` with ``flags`` by ``cc``, from the cache or built now.

    Named ``<stem>_<hash of source and flags>.so`` in :func:`cache_dir`, so a changed source never
    loads a stale library; returned from the cache only when its sha256 is recorded for that name
    (:func:`authentic`), else rebuilt; moved into place atomically, so a concurrent process never
    loads half a file. In read-only mode (:func:`read_only`: the controller host) a library not in the
    cache is built into a private temporary folder instead, and nothing is written to the cache or the
    record. None (with a warning) where the compiler fails: callers then keep CasADi's virtual machine.
    """
    digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:20]
    directory = cache_dir()
    library = directory / f"{stem}_{digest}.so"
    if authentic(library):
        return library
    if read_only():
        return _private_library(source, stem, flags, cc, library.name)
    directory.mkdir(parents=True, exist_ok=True)
    with _build_lock(library):
        if authentic(library):  # built by another process while this one waited
            return library
        if library.exists():
            log.warning("cached %s is not a library this machine built (its sha256 is not recorded for its name):"
                        " rebuilding it", library.name)
            library.unlink(missing_ok=True)
        _remove_abandoned_builds(directory)
        with tempfile.TemporaryDirectory(dir=directory, prefix=f"{_BUILD_PREFIX}{os.getpid()}-") as tmp:
            built = _build(source, stem, flags, cc, Path(tmp), library.name)
            if built is None:
                return None
            digest_built = _sha256(built)
            _record(library.name, digest_built)  # the record first: a library in place always has its record
            os.replace(built, library)
        # a hash file beside the library (an older cache's) proves nothing: the record is the check
        _hash_file(library).unlink(missing_ok=True)
    return library


def authentic(library: Path) -> bool:
    """Whether ``library`` is a file this machine's soarbench built under its name: its sha256 is one this
    process built or checked (in memory), or, for a name this process does not know yet, one in the record
    file (:func:`record_dir`), which this process then keeps in memory. False where it is missing or has no
    record (a library from a cache older than the records: rebuilt once)."""
    try:
        actual = _sha256(library)
    except OSError:
        return False
    expected = _known.get(library.name)
    if expected is None:
        expected = frozenset(_recorded(library.name))
        if actual not in expected:
            return False
        _known[library.name] = expected
    return actual in expected


_BUILD_PREFIX = "build-"


def _build(source: bytes, stem: str, flags: Sequence[str], cc: str, folder: Path, name: str) -> Path | None:
    """Compile ``source`` into ``folder / name``; None (with a warning) where the compiler fails."""
    c_file = folder / f"{stem}.c"
    c_file.write_bytes(source)
    built = folder / name
    log.info("compiling %s (once per source)", stem)
    returncode, stderr = _run_compiler([cc, *flags, str(c_file), "-o", str(built), "-lm"],
                                       record=folder / _COMPILER_RECORD)
    if returncode != 0:
        log.warning("compiling %s failed, using CasADi's virtual machine: %s", stem, stderr.strip()[:500])
        return None
    return built


def _private_library(source: bytes, stem: str, flags: Sequence[str], cc: str, name: str) -> Path | None:
    """Read-only mode: ``name`` built once per process in a private temporary folder (the host's own)."""
    if name not in _private:
        built = _build(source, stem, flags, cc, Path(tempfile.mkdtemp(prefix="soarbench-library-")), name)
        if built is None:
            return None
        _private[name] = built
    return _private[name]


def _record_file(name: str) -> Path:
    return record_dir() / f"{name}.sha256"


def _recorded(name: str) -> list[str]:
    """The sha256s recorded for library ``name`` (oldest first); none where there is no readable record."""
    try:
        lines = _record_file(name).read_text().split()
    except (OSError, UnicodeDecodeError):
        return []
    return [line for line in lines if len(line) == 64 and all(c in "0123456789abcdef" for c in line)]


def _record(name: str, digest: str) -> None:
    """Add ``digest`` to the record of library ``name`` (atomically: a temporary file moved into place, under
    a lock in the record folder) and to this process's memory."""
    folder = record_dir()
    folder.mkdir(parents=True, exist_ok=True)
    record = _record_file(name)
    with open(folder / f"{name}.lock", "a") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)
        hashes = [h for h in _recorded(name) if h != digest][-(MAX_RECORDED_HASHES - 1):] + [digest]
        with tempfile.NamedTemporaryFile("w", dir=folder, prefix=f".{name}.", delete=False) as handle:
            handle.write("\n".join(hashes) + "\n")
        os.replace(handle.name, record)
    _known[name] = frozenset(_known.get(name, frozenset()) | {digest})


def _hash_file(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _remove_abandoned_builds(directory: Path) -> None:
    """Remove build folders whose process is gone (killed with -9 mid-compile); called under the lock."""
    for folder in directory.glob(f"{_BUILD_PREFIX}*"):
        try:
            pid = int(folder.name[len(_BUILD_PREFIX):].split("-", 1)[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _alive(pid):
            _reap_compiler(folder / _COMPILER_RECORD)
            shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


_COMPILER_RECORD = "compiler.pid"  # in a build folder: "<pid> <start time>" of the compiler it runs


def _start_time(pid: int) -> str | None:
    """The start time of process ``pid`` (clock ticks since boot, /proc/PID/stat field 22): with the pid it names
    one process, never a later one that reused the pid. None where it is gone (or there is no /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if fields[0] == "Z" else fields[19]


def _reap_compiler(record: Path) -> None:
    """End the compiler (and its cc1, as) that a killed process left running in its build folder (kill -9 of
    the parent ends the parent alone: the compiler stays in its process group and compiles on)."""
    try:
        pid_text, started = record.read_text().split()
        pid = int(pid_text)
    except (OSError, ValueError):
        return
    if pid > 1 and _start_time(pid) == started:  # that very compiler, not a process that reused its pid
        _kill_tree(pid)


def _run_compiler(command: list[str], record: Path | None = None) -> tuple[int, str]:
    """Run the compiler; interrupted (Ctrl-C, SIGTERM as KeyboardInterrupt), end it with every process it started.

    gcc is a driver: killing it alone leaves cc1 compiling on under PID 1, so its descendants are
    ended too (it stays in the caller's process group, so a killed worker takes it along as well).
    ``record``: where its pid and start time are written, so that the next build reaps it if this process is
    killed with -9 meanwhile (:func:`_remove_abandoned_builds`).
    """
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if record is not None:
        with contextlib.suppress(OSError):
            record.write_text(f"{process.pid} {_start_time(process.pid) or 0}\n")
    try:
        _, stderr = process.communicate()
    except BaseException:
        _kill_tree(process.pid)
        process.wait()
        raise
    return process.returncode, stderr


def _descendants(pid: int) -> list[int]:
    found, stack = [], [pid]
    while stack:
        parent = stack.pop()
        with contextlib.suppress(OSError):
            for task in os.listdir(f"/proc/{parent}/task"):
                with contextlib.suppress(OSError), open(f"/proc/{parent}/task/{task}/children") as handle:
                    children = [int(child) for child in handle.read().split()]
                    found += children
                    stack += children
    return found


def _kill_tree(pid: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGSTOP)  # no new children while the tree is read
    for target in [*_descendants(pid), pid]:
        with contextlib.suppress(OSError):
            os.kill(target, signal.SIGKILL)
