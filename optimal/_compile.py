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
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from soarbench.model.compiled import cached_library, compiler

# -O1: the Hessian code of a 50-sub-step fold is ~10 MB of C; -O2 compiles ~3x longer for ~10 % speed.
NLP_COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")
# A source above LARGE_SOURCE_BYTES is compiled at -O0. The NLPs through Dryden turbulence (64 Fourier
# modes in every RK4 stage) are ~120 MB of C: gcc 12 at -O1 ran for over 20 min past 10 GB and was
# stopped, at -O0 it took 2 min 37 s and 10.8 GB (2-core machine). Same IEEE arithmetic (no fast-math,
# and the baseline x86-64 target has no FMA to contract into), slower code.
LARGE_SOURCE_BYTES = 40_000_000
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
    flags = nlp_compiler_flags(len(source), openmp)
    library = cached_library(source, f"nlp_{name}", flags, cc)
    return generator if library is None else ca.nlpsol(name, "ipopt", str(library), options)


def nlp_compiler_flags(source_bytes: int, openmp: bool = False) -> tuple[str, ...]:
    """The compiler flags for an NLP's C source of ``source_bytes`` (-O0 above LARGE_SOURCE_BYTES)."""
    flags = LARGE_NLP_COMPILER_FLAGS if source_bytes > LARGE_SOURCE_BYTES else NLP_COMPILER_FLAGS
    return (*flags, "-fopenmp") if openmp else flags
