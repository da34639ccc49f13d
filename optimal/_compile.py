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
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from soarbench.model.compiled import cached_library, compiler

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
        openmp: compile with ``-fopenmp`` (for maps built with ``"openmp"`` parallelisation).
    """
    generator = ca.nlpsol(name, "ipopt", nlp, options)
    cc = compiler()
    if cc is None or os.environ.get("SOARBENCH_NO_COMPILE"):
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
