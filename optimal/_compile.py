"""IPOPT solvers whose NLP functions run as native code, cached on disk (private).

CasADi can write the functions an NLP solver calls (objective, constraints, their gradient, Jacobian
and the Lagrangian's Hessian) as C (``nlpsol(...).generate_dependencies``) and load them back from a
shared library (``nlpsol(name, "ipopt", "lib.so")``; CasADi user guide, "Generating code for NLP
dependencies"). For the 6-DOF interface reference this is what makes IPOPT usable at all: the
Jacobian of one 1 s ``Plant.step`` (50 RK4 sub-steps) costs ~1.2 ms in C against ~7 ms in CasADi's
virtual machine, and every iteration needs one per node.

The library is named by the hash of its C source and the compiler flags (as in
:mod:`soarbench.model.compiled`), in the same cache folder, so a model change can never load a stale
library and a second process reuses the first one's build. Without a C compiler the solver runs in
the virtual machine (same numbers, slower).

Every solver here has an IPOPT iteration callback (:class:`IterationWatch`): inside a :func:`reporting`
block it writes a progress line every few iterations. And the nodes of an ``"openmp"`` map are said to run
serially only where they do (:func:`openmp_maps`).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from soarbench.model.compiled import cached_library, compiler, compiling_disabled

# -O1: the Hessian code of a 50-sub-step fold is ~10 MB of C; -O2 compiles ~3x longer for ~10 % speed.
NLP_COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")
# A source whose largest function is above LARGE_FUNCTION_BYTES is compiled at -O0: gcc's time and
# memory grow faster than linearly with the size of one function, not with the file's. Measured on
# this 2-core machine (gcc 12): the paper-t6 interface NLP with the Dryden step written out (123 MB, its
# Hessian piece alone 23.5 MB) ran past 20 min and 10 GB at -O1 and was stopped, and built at -O0 in
# 2 min 37 s (10.8 GB); with its winds called (realisation_step: 72 MB, largest function 9.1 MB) it
# builds at -O1 in 127 s (1.7 GB); a thermal's NLP is 13 MB (largest 2.8 MB). -O0 is the same IEEE
# arithmetic (no fast-math, and the baseline x86-64 target has no FMA to contract into), slower code.
LARGE_FUNCTION_BYTES = 15_000_000
LARGE_NLP_COMPILER_FLAGS = ("-O0", "-fPIC", "-shared")


def compiled_nlpsol(name: str, nlp: dict[str, Any], options: dict[str, Any],
                    openmp: bool = False) -> ca.Function:
    """``casadi.nlpsol(name, "ipopt", nlp, options)`` with its NLP functions compiled (cached).

    Args:
        name: solver name (also names the library file).
        nlp: the symbolic NLP dict (``x``, ``p``, ``f``, ``g``).
        options: nlpsol options; those that change which functions exist (the Hessian
            approximation) must be the same at generation and at load, so they are used for both.
        openmp: compile with ``-fopenmp`` (for maps built with ``"openmp"`` parallelisation). Where
            the virtual machine runs the NLP instead (no compiler), or OMP_NUM_THREADS is 1, one line
            says, once per process, that the nodes run one after another.
    """
    with openmp_maps(openmp):
        generator = ca.nlpsol(name, "ipopt", nlp, options)
        cc = compiler()
        if cc is None or compiling_disabled():
            if openmp:
                why = "SOARBENCH_NO_COMPILE is set" if cc is not None else "no C compiler was found"
                _say_serial(f"{why}, so CasADi's virtual machine runs the NLP, and this casadi build has no OpenMP")
            return generator
        with tempfile.TemporaryDirectory() as tmp:
            c_name = f"{name}.c"
            cwd = os.getcwd()
            try:  # generate_dependencies writes into the working directory
                os.chdir(tmp)
                generator.generate_dependencies(c_name)
            finally:
                os.chdir(cwd)
            source = Path(tmp, c_name).read_bytes()
    flags = nlp_compiler_flags(source, openmp)
    library = cached_library(source, f"nlp_{name}", flags, cc)
    if openmp and library is None:
        _say_serial("its C did not compile, so CasADi's virtual machine runs the NLP, and this casadi build has no"
                    " OpenMP")
    elif openmp and openmp_threads() == 1:
        _say_serial("OMP_NUM_THREADS=1")
    return generator if library is None else ca.nlpsol(name, "ipopt", str(library), options)


def nlp_compiler_flags(source: bytes, openmp: bool = False) -> tuple[str, ...]:
    """The compiler flags for an NLP's C ``source``: -O0 where one function is above LARGE_FUNCTION_BYTES."""
    flags = LARGE_NLP_COMPILER_FLAGS if largest_function_bytes(source) > LARGE_FUNCTION_BYTES else NLP_COMPILER_FLAGS
    return (*flags, "-fopenmp") if openmp else flags


def largest_function_bytes(source: bytes) -> int:
    """Bytes from one generated function's definition to the next one's (CasADi writes them one after another)."""
    starts = [m.start() for m in _FUNCTION_START.finditer(source)]
    if not starts:
        return len(source)
    return max(end - start for start, end in zip(starts, [*starts[1:], len(source)], strict=True))


_FUNCTION_START = re.compile(rb"^static int casadi_f\d+\(", re.MULTILINE)


# ------------------------------------------------------------------ OpenMP: parallel nodes, one true line

# CasADi's Python wheel is built without WITH_OPENMP, so every ``Function.map(n, "openmp")`` (and each
# derivative of one that nlpsol builds) warns that it "falls back to serial evaluation": 8 lines for an
# interface NLP. That is true of CasADi's virtual machine only. The generated C of such a map holds
# ``#pragma omp parallel for`` over its nodes; compiled with -fopenmp it links libgomp and calls
# GOMP_parallel. Measured on this 2-core machine (the 8-node interface NLP, one evaluation of the compiled
# Lagrangian Hessian, 20-60 evaluations averaged, two runs with other jobs on both cores, load 2.4 and 4):
# -fopenmp 51 and 56 ms of wall for 48 and 47 ms of CPU, serial C 77 and 75 ms for 47 and 43 ms, and one
# thread more in the process (5 against 4: OpenMP's worker); alone, a 100-node solve took 82.5 s against
# 143.6 s serial, the same 141 iterations (README "Speed"). So the nodes run in threads: the warning is
# dropped where that C runs, and one line of our own says so where the virtual machine runs the NLP.
_OPENMP_FALLBACK = "not compiled with WITH_OPENMP=ON"
_serial_said = False


class _DropOpenMPFallback(io.TextIOBase):
    """A text stream passing every line to ``target`` but CasADi's OpenMP fallback warning."""

    def __init__(self, target) -> None:
        self.target, self.pending, self.dropped = target, "", 0

    def write(self, text: str) -> int:
        self.pending += text
        *lines, self.pending = self.pending.split("\n")
        for line in lines:
            if _OPENMP_FALLBACK in line:
                self.dropped += 1
            else:
                self.target.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        if self.pending and _OPENMP_FALLBACK not in self.pending:
            self.target.write(self.pending)
        self.pending = ""
        self.target.flush()


@contextlib.contextmanager
def openmp_maps(openmp: bool) -> Iterator[None]:
    """Build an NLP whose maps are ``"openmp"`` (when ``openmp``) without CasADi's fallback warnings.

    CasADi writes them through Python's ``sys.stderr`` (casadi 3.6-3.7), so they are filtered there;
    any other line passes. Whether the nodes then really run in parallel is said by
    :func:`compiled_nlpsol`, which knows whether the -fopenmp C or the virtual machine runs them.
    """
    if not openmp:
        yield
        return
    stream = _DropOpenMPFallback(sys.stderr)
    try:
        with contextlib.redirect_stderr(stream):
            yield
    finally:
        stream.flush()


def _say_serial(why: str) -> None:
    """One line, once per process, where nodes asked to run in parallel run one after another."""
    global _serial_said
    if not _serial_said:
        _serial_said = True
        print(f"note: --openmp: the NLP's nodes run one after another, not in parallel: {why}", file=sys.stderr,
              flush=True)


def openmp_threads() -> int | None:
    """OMP_NUM_THREADS as a positive integer where it is set to one, else None (OpenMP's default: every core)."""
    value = os.environ.get("OMP_NUM_THREADS", "").split(",")[0].strip()
    return int(value) if value.isdigit() and int(value) > 0 else None


# ------------------------------------------------------------------ progress of IPOPT, and estimates

# What building an NLP costs, measured on this 2-core machine (gcc 12): CasADi writes the C of the 8-node
# interface NLP and gcc -O1 builds it in 110 s beside other jobs (~80 s of CPU idle, tests/optimal); paper-t6's
# per-seed NLP 127 s; a library already in the cache loads in ~1 s. The C does not grow with the nodes
# (one step Function, mapped), so neither does this.
NLP_BUILD_NOTE = ("~1-3 min where gcc must compile its C (once per air structure and horizon), seconds from the"
                  " disk cache")
PROGRESS_EVERY = 10  # IPOPT iterations between two progress lines: ~5-60 s of a 100 s interface solve
_reporting: list[tuple[str, int, Callable[[str], None]]] = []  # the open reporting() contexts, innermost last


@contextlib.contextmanager
def reporting(prefix: str, every: int = PROGRESS_EVERY,
              write: Callable[[str], None] | None = None) -> Iterator[None]:
    """Within the block, :func:`report` writes ``prefix: line`` and every :class:`IterationWatch` solve a
    progress line per ``every`` IPOPT iterations (stdout, flushed, by default). Outside any such block
    (the MPC controller, the tests' direct solves) nothing is written."""
    _reporting.append((prefix, max(1, int(every)), write or _print_flushed))
    try:
        yield
    finally:
        _reporting.pop()


def _print_flushed(line: str) -> None:
    print(line, flush=True)


def report(line: str) -> None:
    """Write ``line`` under the innermost :func:`reporting` context's prefix; nothing outside one."""
    if _reporting:
        prefix, _, write = _reporting[-1]
        write(f"{prefix}: {line}")


class IterationWatch(ca.Callback):
    """IPOPT's iteration callback of one NLP (nlpsol's ``iteration_callback`` option).

    Called by IPOPT once per iteration (iteration 0 is the start) with the iterate's outputs; it hands the
    decision vector and objective to ``watch`` where one is set, and writes a progress line every
    ``every`` iterations of a :func:`reporting` context: the iteration, the NLP's energy gain
    (-objective x ``energy_scale``, J/kg; an iterate need not satisfy the dynamics yet, so this is not a
    flight's energy) and the seconds since the solve began. Never stops IPOPT (returns 0). It costs one
    copy of the iterate per iteration: microseconds against the ~0.1-5 s of an iteration here.
    """

    def __init__(self, name: str, n_x: int, n_g: int, n_p: int, energy_scale: float) -> None:
        ca.Callback.__init__(self)
        self.sizes = {"x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "lam_p": n_p, "f": 1}
        self.energy_scale = energy_scale
        self.watch: Callable[[np.ndarray, float], None] | None = None
        self.what, self.calls, self.started = "", 0, time.perf_counter()
        self.construct(name, {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = self.sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size) if size else ca.Sparsity(0, 0)

    def eval(self, arg):
        objective = float(arg[1])
        if self.watch is not None:
            self.watch(np.asarray(arg[0]).ravel(), objective)
        iteration, self.calls = self.calls, self.calls + 1
        if _reporting and iteration and iteration % _reporting[-1][1] == 0:
            report(f"{self.what}iteration {iteration}: NLP energy gain {-objective * self.energy_scale:+.1f} J/kg,"
                   f" {time.perf_counter() - self.started:.0f} s")
        return [0]

    def solve(self, solver: ca.Function, what: str = "", **arguments) -> dict:
        """``solver(**arguments)`` (the nlpsol this callback is given to), its iterations counted from 0 and
        reported as ``what`` (e.g. ``"start 1/2 (label), "``); ends with a line of IPOPT's status."""
        self.what, self.calls, self.started = what, 0, time.perf_counter()
        solution = solver(**arguments)
        stats = solver.stats()
        report(f"{what}IPOPT {stats.get('return_status', 'unknown')} after {int(stats.get('iter_count', 0))}"
               f" iterations, {time.perf_counter() - self.started:.0f} s")
        return solution
