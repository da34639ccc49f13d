"""Compile CasADi Functions to native code, cached on disk.

CasADi generates C for a Function; gcc turns it into a shared library that ``casadi.external`` loads
back as a Function with the same signature and bit-identical results (the generated code performs the
same operations in the same order). This is what makes the batched simulator fast (README, Speed).

The cache folder is ``$SOARBENCH_CACHE`` or ``~/.cache/soarbench``; a library is named by the hash of
its C source and the compiler flags, so a model change can never load a stale library; a file lock
next to it makes concurrent processes build it once. Where no C compiler is found the Function is
returned as it is (CasADi's virtual machine: same numbers, slower).
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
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
    if library.exists():
        return library
    directory.mkdir(parents=True, exist_ok=True)
    with _build_lock(library):
        if library.exists():  # built by another process while this one waited
            return library
        with tempfile.TemporaryDirectory(dir=directory) as tmp:
            c_file = Path(tmp, f"{stem}.c")
            c_file.write_bytes(source)
            built = Path(tmp, library.name)
            log.info("compiling %s (once per source)", stem)
            result = subprocess.run([cc, *flags, str(c_file), "-o", str(built), "-lm"],
                                    capture_output=True, text=True, check=False)
            if result.returncode != 0:
                log.warning("compiling %s failed, using CasADi's virtual machine: %s",
                            stem, result.stderr.strip()[:500])
                return None
            os.replace(built, library)
    return library
