"""Compile CasADi Functions to native code, cached on disk.

CasADi generates C for a Function; gcc turns it into a shared library that ``casadi.external`` loads
back as a Function with the same signature and bit-identical results (the generated code performs the
same operations in the same order). This is what makes the batched simulator fast (README, Speed).

The cache folder is ``$SOARBENCH_CACHE`` or ``~/.cache/soarbench``; a library is named by the hash of
its C source and the compiler flags, so a model change can never load a stale library; a file lock
next to it makes concurrent processes build it once. Where no C compiler is found the Function is
returned as it is (CasADi's virtual machine: same numbers, slower).

A damaged cache is never loaded: each library has its sha256 beside it (``<name>.so.sha256``, written
before the library is moved into place) and is checked before every load; a library that does not
match (corrupted, truncated: once a SIGBUS or "handle!=nullptr" in every episode) is rebuilt. A
library of an older cache without a hash file is checked for a complete ELF image, then hashed.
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
import struct
import subprocess
import sys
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


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compile_function(function: ca.Function) -> ca.Function:
    """The same Function as native code (cached), or ``function`` itself where no compiler exists."""
    cc = compiler()
    if cc is None or os.environ.get("SOARBENCH_NO_COMPILE"):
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
    loads a stale library; moved into place atomically, so a concurrent process never loads half a
    file. None (with a warning) where the compiler fails: callers then keep CasADi's virtual machine.
    """
    digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:20]
    directory = cache_dir()
    library = directory / f"{stem}_{digest}.so"
    if library.exists() and _intact(library):
        return library
    directory.mkdir(parents=True, exist_ok=True)
    with _build_lock(library):
        if library.exists() and _intact(library):  # built by another process while this one waited
            return library
        if library.exists():
            log.warning("cached %s is damaged (its sha256 does not match): rebuilding it", library.name)
            library.unlink(missing_ok=True)
        _remove_abandoned_builds(directory)
        with tempfile.TemporaryDirectory(dir=directory, prefix=f"{_BUILD_PREFIX}{os.getpid()}-") as tmp:
            c_file = Path(tmp, f"{stem}.c")
            c_file.write_bytes(source)
            built = Path(tmp, library.name)
            log.info("compiling %s (once per source)", stem)
            returncode, stderr = _run_compiler([cc, *flags, str(c_file), "-o", str(built), "-lm"],
                                               record=Path(tmp, _COMPILER_RECORD))
            if returncode != 0:
                log.warning("compiling %s failed, using CasADi's virtual machine: %s", stem, stderr.strip()[:500])
                return None
            hash_file = _hash_file(library)
            temporary_hash = Path(tmp, hash_file.name)
            temporary_hash.write_text(_sha256(built) + "\n")
            os.replace(temporary_hash, hash_file)  # the hash first: a library in place always has its hash
            os.replace(built, library)
    return library


_BUILD_PREFIX = "build-"


def _hash_file(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _intact(library: Path) -> bool:
    """Whether ``library`` is the file that was built: its sha256 matches the one written beside it.

    A library without a hash file (a cache older than the check) is accepted when it is a complete ELF
    image (the section headers, at the end of the file, are all there) and gets its hash written now.
    """
    hash_file = _hash_file(library)
    try:
        if hash_file.exists():
            return hash_file.read_text().strip() == _sha256(library)
        if not _complete_elf(library):
            return False
        with contextlib.suppress(OSError):
            hash_file.write_text(_sha256(library) + "\n")
        return True
    except OSError:
        return False


def _complete_elf(path: Path) -> bool:
    """An ELF file whose section header table lies within the file (a truncated copy fails)."""
    try:
        with open(path, "rb") as handle:
            header = handle.read(64)
        size = path.stat().st_size
    except OSError:
        return False
    if len(header) < 64 or header[:4] != b"\x7fELF":
        return sys.platform == "darwin" or os.name == "nt"  # Mach-O / PE: only the hash check applies
    little = header[5] == 1
    if header[4] == 2:  # 64-bit
        shoff, = struct.unpack_from("<Q" if little else ">Q", header, 0x28)
        shentsize, shnum = struct.unpack_from("<HH" if little else ">HH", header, 0x3A)
    else:
        shoff, = struct.unpack_from("<I" if little else ">I", header, 0x20)
        shentsize, shnum = struct.unpack_from("<HH" if little else ">HH", header, 0x2E)
    return 0 < shoff and shoff + shentsize * shnum <= size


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
