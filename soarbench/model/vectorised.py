"""The plant's step across gliders in SIMD registers: one vector lane per glider.

``Plant.native_step`` is CasADi's generated C for one glider, compiled without vector instructions: each
operation of the RK4 sub-step works on one double. This module writes its own C from the same SX
algorithm (:attr:`Plant.substep`, instruction by instruction, in CasADi's order; called Functions, such
as Dryden's mode sums, written inline) in which every work variable is a vector of ``lanes`` doubles, one
per glider (GCC's vector extensions), so that each arithmetic operation is one vector instruction.

The numbers. Addition, subtraction, multiplication, division, square root, comparisons, selections,
min/max and absolute value are IEEE-exact per lane, so they give exactly the scalar code's bits for the
same inputs: the operations are the same and in the same order, the compiler may not contract them
(``-ffp-contract=off``, no ``-ffast-math``) and constants are written as exact hexadecimal literals. The
transcendentals (sin, cos, exp, log1p, asin, atan2, pow, ...) come in two kinds:

* ``exact=True``: each lane calls the scalar libm, as the scalar code does. The step is then
  ``native_step``'s bit for bit (``tests/model/test_vectorised.py``); the arithmetic alone is vectorised.
  This is what ``Plant.batch_step`` flies by default, so that a batch flight and its single-glider
  replay (the harness's, a search's confirmation to 1e-9 J/kg) agree exactly.
* ``exact=False`` (fast): glibc's vector math library, libmvec (``_ZGV<isa>N<lanes>v_<name>``), within
  4 ulp where the scalar libm is within 1: a lane differs from ``native_step`` by a few ulp per
  transcendental, carried through the step, at most 1e-12 relative per element (to max(|value|, 1e-2))
  per sub-step (the tests). Not bit-identical, so a chained flight parts from the scalar one as the
  dynamics amplify an ulp: over 300 s of a 6-DOF flight in a thermal its energy by up to ~3e-9 J/kg,
  in Dryden turbulence by far more (``Plant.batch_step(n, fast=True)``).

Every lane is computed by the same instructions as every other (a short block is padded with copies of
its last glider), so a glider's result never depends on which other gliders share its batch, nor on the
batch's size.

The instruction set is chosen at run time from what this CPU offers (``/proc/cpuinfo``): AVX-512
(8 lanes), AVX2 (4 lanes) or SSE2 (2 lanes, any x86-64); the flags go into the library's hash, so a
cache shared between machines never loads a library built for another CPU's instructions. Elsewhere (not
x86-64 Linux, no compiler, for the fast kind no libmvec, ``SOARBENCH_NO_COMPILE`` or
``SOARBENCH_VECTORISE=0``) :func:`vector_step` and :func:`batch_step` return None: the caller keeps the
scalar batch.

Measured (``benchmarks/sim_speed.py``; the choice of layout too: the same C as scalar statements in a
``#pragma omp simd`` loop gives the same bits and speed once gcc's sin/cos-to-sincos merging is kept
out, which otherwise stops it vectorising; the vector types do not depend on the auto-vectoriser).

Compilation and the cache are :func:`soarbench.model.compiled.cached_library`'s (hash-named, locked,
sha256 recorded before a library is loaded).

Calling a batch on numpy arrays. A CasADi Function called with numpy arrays converts each to a ``DM`` and
its result back: at N = 512 that is about a third of a fast call's CPU time (``benchmarks/sim_speed.py``,
``call_overhead``). :class:`Buffered` (``Plant.batch_step(n, fast, buffered=True)``) calls the same
Function through a CasADi ``FunctionBuffer`` that points into numpy arrays it owns, as
:class:`soarbench.flight.Flight` does for one glider: the inputs are copied into those arrays, the
compiled code runs on them, and the result is copied out. The same Function on the same doubles: the
same numbers to the bit, whichever kind of lanes (or the scalar batch) it is.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import platform
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from soarbench.model.compiled import cached_library, compiler, compiling_disabled

if TYPE_CHECKING:
    from soarbench.model.plant import Plant

log = logging.getLogger(__name__)

DISABLE_VARIABLE = "SOARBENCH_VECTORISE"  # "0": no vector library (the scalar batch)

# the flags common to every target: -O2 as the scalar library, plus what the vector code needs and what
# keeps its arithmetic the scalar code's: no FMA contraction (AVX-512 and AVX2 machines have FMA), no
# fast-math; -fno-math-errno lets sqrt be the vector instruction (the same correctly rounded result);
# --no-undefined: a libmvec without a needed function fails the build instead of the first call.
BASE_FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-math-errno", "-Wl,--no-undefined")


@dataclass(frozen=True)
class Target:
    """One vector instruction set: its lanes (doubles per register), gcc flags and libmvec names."""

    name: str
    lanes: int
    flags: tuple[str, ...]
    mvec_isa: str  # the libmvec (x86-64 vector ABI) letter: b SSE, d AVX2, e AVX-512
    sqrt: str  # the vector square root intrinsic
    cpu_flags: tuple[str, ...]  # what /proc/cpuinfo must list

    def mvec(self, function: str, arity: int) -> str:
        return f"_ZGV{self.mvec_isa}N{self.lanes}{'v' * arity}_{function}"


TARGETS = {
    "avx512": Target("avx512", 8, ("-mavx512f", "-mavx512dq", "-mavx512vl", "-mavx2", "-mfma"), "e",
                     "_mm512_sqrt_pd", ("avx512f", "avx512dq", "avx512vl", "avx2", "fma")),
    "avx2": Target("avx2", 4, ("-mavx2", "-mfma"), "d", "_mm256_sqrt_pd", ("avx2", "fma")),
    "sse2": Target("sse2", 2, (), "b", "_mm_sqrt_pd", ("sse2",)),
}
PREFERENCE = ("avx512", "avx2", "sse2")  # widest first (measured: benchmarks/sim_speed.py)


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """This CPU's feature flags (Linux's /proc/cpuinfo); empty where there is none to read."""
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("flags"):
                    return frozenset(line.split(":", 1)[1].split())
    except OSError:
        pass
    return frozenset()


def detect_target(preferred: str | None = None) -> Target | None:
    """The widest target this CPU runs (or ``preferred``, where it runs it); None off x86-64 Linux."""
    if platform.machine().lower() not in ("x86_64", "amd64") or not platform.system() == "Linux":
        return None
    flags = cpu_flags()
    names = (preferred,) if preferred else PREFERENCE
    for name in names:
        target = TARGETS[name]
        if all(flag in flags for flag in target.cpu_flags):
            return target
    return None


class Unsupported(ValueError):
    """The Function uses an operation the vector emitter does not write."""


# unary libmvec functions, by CasADi operation
_MVEC_UNARY = {
    ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan",
    ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ATAN: "atan", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh",
    ca.OP_TANH: "tanh", ca.OP_ASINH: "asinh", ca.OP_ACOSH: "acosh", ca.OP_ATANH: "atanh",
    ca.OP_LOG1P: "log1p", ca.OP_EXPM1: "expm1", ca.OP_ERF: "erf",
}
_MVEC_BINARY = {ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_ATAN2: "atan2", ca.OP_HYPOT: "hypot"}

# exact operations: C expressions of a (and b) in vector types (V: double lanes; VL: long lanes; masks as
# VL of all-ones / zero, as GCC's vector comparisons give them). Each is the scalar CasADi C's result
# per lane, bit for bit: ``(c?x:0)`` keeps x where c != 0 (NaN included) and gives +0 elsewhere.
_EXACT = {
    ca.OP_ASSIGN: "{a}",
    ca.OP_ADD: "{a} + {b}",
    ca.OP_SUB: "{a} - {b}",
    ca.OP_MUL: "{a} * {b}",
    ca.OP_DIV: "{a} / {b}",
    ca.OP_NEG: "-{a}",
    ca.OP_SQ: "{a} * {a}",
    ca.OP_TWICE: "TWO * {a}",
    ca.OP_INV: "ONE / {a}",
    ca.OP_SQRT: "VSQRT({a})",
    ca.OP_FABS: "(V)((VL){a} & ABS_MASK)",
    ca.OP_LT: "TRUTH({a} < {b})",
    ca.OP_LE: "TRUTH({a} <= {b})",
    ca.OP_EQ: "TRUTH({a} == {b})",
    ca.OP_NE: "TRUTH({a} != {b})",
    ca.OP_NOT: "TRUTH({a} == ZERO)",
    ca.OP_AND: "TRUTH(({a} != ZERO) & ({b} != ZERO))",
    ca.OP_OR: "TRUTH(({a} != ZERO) | ({b} != ZERO))",
    ca.OP_IF_ELSE_ZERO: "(V)((VL){b} & ({a} != ZERO))",
    # C's fmax/fmin (glibc: maxsd/minsd, the other argument where one is NaN): a where a > b (a < b) or b
    # is NaN, else b
    ca.OP_FMAX: "SELECT(({a} > {b}) | ({b} != {b}), {a}, {b})",
    ca.OP_FMIN: "SELECT(({a} < {b}) | ({b} != {b}), {a}, {b})",
    # casadi_sign: -1 below zero, 1 above, x itself at +-0 and NaN
    ca.OP_SIGN: "SELECT({a} < ZERO, -ONE, SELECT({a} > ZERO, ONE, {a}))",
}


def _literal(value: float) -> str:
    if math.isnan(value):
        return "__builtin_nan(\"\")"
    if math.isinf(value):
        return "__builtin_inf()" if value > 0 else "(-__builtin_inf())"
    return value.hex()  # C99 hexadecimal: the exact double


class _Emitter:
    """Writes one SX Function's algorithm as vector C statements, in CasADi's order, one variable each."""

    def __init__(self, target: Target, exact: bool = False) -> None:
        self.target = target
        self.exact = exact
        self.lines: list[str] = []
        self.count = 0
        self.mvec: dict[str, int] = {}  # libmvec functions used -> arity
        self.libm: dict[str, int] = {}  # exact: libm functions called lane by lane -> arity

    def fresh(self) -> str:
        self.count += 1
        return f"t{self.count}"

    def emit(self, function: ca.Function, inputs: list[str], depth: int = 0) -> list[str | None]:
        """Statements computing ``function`` of the flat nonzeros ``inputs`` (C names); its flat outputs' names."""
        if not function.is_a("SXFunction"):
            raise Unsupported(f"{function.name()} is not an SX Function")
        if depth > 8:
            raise Unsupported("calls nested too deep")
        in_offsets = _offsets([function.nnz_in(i) for i in range(function.n_in())])
        out_offsets = _offsets([function.nnz_out(i) for i in range(function.n_out())])
        outputs: list[str | None] = ["ZERO"] * out_offsets[-1]  # CasADi's outputs start at zero
        work: dict[int, str] = {}
        called = function.find_functions() if any(
            function.instruction_id(k) == ca.OP_CALL for k in range(function.n_instructions())) else []
        for k in range(function.n_instructions()):
            op = function.instruction_id(k)
            args = function.instruction_input(k)
            res = function.instruction_output(k)
            if op == ca.OP_INPUT:
                work[res[0]] = inputs[in_offsets[args[0]] + args[1]]
            elif op == ca.OP_OUTPUT:
                outputs[out_offsets[res[0]] + res[1]] = work[args[0]]
            elif op == ca.OP_CONST:
                name = self.fresh()
                self.lines.append(f"const V {name} = SPLAT({_literal(float(function.instruction_constant(k)))});")
                work[res[0]] = name
            elif op == ca.OP_CALL:
                inner = _called(called, len(args), len(res))
                values = self.emit(inner, [work[a] for a in args], depth + 1)
                for index, value in zip(res, values, strict=True):
                    if index >= 0:
                        work[index] = value if value is not None else "ZERO"
            else:
                name = self.fresh()
                a = work[args[0]]
                b = work[args[1]] if len(args) > 1 else None
                self.lines.append(f"const V {name} = {self.expression(op, a, b)};")
                work[res[0]] = name
        return outputs

    def expression(self, op: int, a: str, b: str | None) -> str:
        if op in _EXACT:
            return _EXACT[op].format(a=a, b=b)
        if self.exact and (op in _MVEC_UNARY or op in _MVEC_BINARY):
            function, arity = (_MVEC_UNARY[op], 1) if op in _MVEC_UNARY else (_MVEC_BINARY[op], 2)
            self.libm[function] = arity
            return f"lanes_{function}({a})" if arity == 1 else f"lanes_{function}({a}, {b})"
        if op in _MVEC_UNARY:
            symbol = self.target.mvec(_MVEC_UNARY[op], 1)
            self.mvec[symbol] = 1
            return f"{symbol}({a})"
        if op in _MVEC_BINARY:
            symbol = self.target.mvec(_MVEC_BINARY[op], 2)
            self.mvec[symbol] = 2
            return f"{symbol}({a}, {b})"
        raise Unsupported(f"operation {op} has no vector form here")


def _offsets(sizes: list[int]) -> list[int]:
    offsets = [0]
    for size in sizes:
        offsets.append(offsets[-1] + size)
    return offsets


def _called(functions: list[ca.Function], n_args: int, n_res: int) -> ca.Function:
    """The one called Function with this many input and output nonzeros (CasADi's instruction has no name)."""
    matches = [f for f in functions if f.nnz_in() == n_args and f.nnz_out() == n_res]
    if len(matches) != 1:
        raise Unsupported(f"cannot tell which Function a call ({n_args} -> {n_res} nonzeros) is")
    return matches[0]


_PRELUDE = """\
/* Generated by soarbench.model.vectorised: {title}. One vector lane per glider. */
#include <immintrin.h>
#include <string.h>

typedef long long casadi_int;
typedef double V __attribute__((vector_size({bytes})));
typedef long long VL __attribute__((vector_size({bytes})));
#define LANES {lanes}
#define SPLAT(x) ((V){{{splat}}})
#define ZERO SPLAT(0.0)
#define ONE SPLAT(1.0)
#define TWO SPLAT(2.0)
#define ABS_MASK ((VL){{{abs_mask}}})
#define TRUTH(mask) ((V)((VL)ONE & (mask)))
#define SELECT(mask, x, y) ((V)(((VL)(x) & (mask)) | ((VL)(y) & ~(mask))))
#define VSQRT(x) ((V){sqrt}(x))
"""


def source(function: ca.Function, substeps: int, name: str, target: Target, exact: bool = False) -> str:
    """C for ``name``: ``substeps`` repetitions of ``function(state, command, air) -> next_state`` (an SX
    Function, the command and air held) over one block of ``target.lanes`` gliders, as a CasADi external
    (columns = gliders, the signature of ``Plant.step`` mapped over the block). ``exact``: the transcendentals
    through the scalar libm, lane by lane (the scalar code's very calls: bit-identical results), instead of
    libmvec's vector functions."""
    if function.n_in() != 3 or function.n_out() != 1:
        raise Unsupported("expected (state, command, air) -> next_state")
    sizes = [function.nnz_in(i) for i in range(3)]
    n_state = sizes[0]
    if function.nnz_out(0) != n_state or any(not function.sparsity_in(i).is_dense() for i in range(3)):
        raise Unsupported("expected dense columns and a next state of the state's size")
    lanes = target.lanes
    emitter = _Emitter(target, exact)
    names = [f"s[{i}]" for i in range(sizes[0])] + [f"u[{i}]" for i in range(sizes[1])] \
        + [f"p[{i}]" for i in range(sizes[2])]
    outputs = emitter.emit(function, names)
    body = "\n    ".join(emitter.lines)
    stores = "\n    ".join(f"next[{i}] = {value};" for i, value in enumerate(outputs))
    splat = ", ".join(["(x)"] * lanes)
    abs_mask = ", ".join(["0x7fffffffffffffffLL"] * lanes)
    declarations = "\n".join(
        f"extern V {symbol}({', '.join(['V'] * arity)});" for symbol, arity in sorted(emitter.mvec.items()))
    if emitter.libm:  # the lanes past the block's count (padding) are not worth a libm call: they keep x
        declarations = "#include <math.h>\n" + "\n".join(
            f"#define lanes_{f}(x) lanes1_{f}(x, count)\n"
            f"static inline V lanes1_{f}(V x, int count) {{ V r = x; for (int l = 0; l < count; ++l) r[l] = {f}(x[l]);"
            " return r; }"
            if arity == 1 else
            f"#define lanes_{f}(x, y) lanes2_{f}(x, y, count)\n"
            f"static inline V lanes2_{f}(V x, V y, int count) {{ V r = x; for (int l = 0; l < count; ++l)"
            f" r[l] = {f}(x[l], y[l]); return r; }}"
            for f, arity in sorted(emitter.libm.items())) + ("\n" + declarations if declarations else "")
    n_state, n_command, n_air = sizes
    title = f"{function.name()} x {substeps}, {target.name}" + (", exact (libm)" if exact else "")
    externals = "\n".join(_external(f"{name}_{width}", width, sizes) for width in range(1, lanes + 1))
    return _PRELUDE.format(title=title, bytes=8 * lanes,
                           lanes=lanes, splat=splat, abs_mask=abs_mask, sqrt=target.sqrt) + f"""
{declarations}

static void substep(const V* restrict s, const V* restrict u, const V* restrict p, V* restrict next, int count) {{
    (void)count;
    {body}
    {stores}
}}

/* gather column j (glider j, or the block's last where j is past the count) of a rows x count array */
static void gather(const double* x, int rows, int count, V* out) {{
    for (int i = 0; i < rows; ++i) {{
        double lane[LANES];
        for (int j = 0; j < LANES; ++j) lane[j] = x ? x[(j < count ? j : count - 1) * rows + i] : 0.0;
        memcpy(&out[i], lane, sizeof lane);
    }}
}}

/* {substeps} sub-steps of `count` (1 .. LANES) gliders: x, u, p, y rows x count, glider-major */
static void block(const double* x, const double* u, const double* p, double* y, int count) {{
    V s[{n_state}], next[{n_state}], c[{max(n_command, 1)}], q[{max(n_air, 1)}];
    gather(x, {n_state}, count, s);
    gather(u, {n_command}, count, c);
    gather(p, {n_air}, count, q);
    for (int k = 0; k < {substeps}; ++k) {{
        substep(s, c, q, next, count);
        memcpy(s, next, sizeof s);
    }}
    if (!y) return;
    for (int i = 0; i < {n_state}; ++i) {{
        double lane[LANES];
        memcpy(lane, &s[i], sizeof lane);
        for (int j = 0; j < count; ++j) y[j * {n_state} + i] = lane[j];
    }}
}}

/* the block as CasADi externals {name}_<width>(state[{n_state}x<width>], command[{n_command}x<width>],
   air[{n_air}x<width>]) -> next_state[{n_state}x<width>], one per width 1 .. LANES */
{externals}
"""


def _external(symbol: str, width: int, sizes: list[int]) -> str:
    """CasADi's external interface of ``block`` over ``width`` gliders, named ``symbol``."""
    sparsity = "\n".join(f"static const casadi_int {symbol}_s{i}[3] = {{{rows}, {width}, 1}};"
                          for i, rows in enumerate(sizes))
    return f"""{sparsity}
int {symbol}(const double** arg, double** res, casadi_int* iw, double* w, int mem) {{
    (void)iw; (void)w; (void)mem;
    block(arg[0], arg[1], arg[2], res[0], {width});
    return 0;
}}
int {symbol}_checkout(void) {{ return 0; }}
void {symbol}_release(int mem) {{ (void)mem; }}
void {symbol}_incref(void) {{}}
void {symbol}_decref(void) {{}}
casadi_int {symbol}_n_in(void) {{ return 3; }}
casadi_int {symbol}_n_out(void) {{ return 1; }}
double {symbol}_default_in(casadi_int i) {{ (void)i; return 0; }}
const char* {symbol}_name_in(casadi_int i) {{
    switch (i) {{ case 0: return "state"; case 1: return "command"; case 2: return "air"; default: return 0; }}
}}
const char* {symbol}_name_out(casadi_int i) {{ return i == 0 ? "next_state" : 0; }}
const casadi_int* {symbol}_sparsity_in(casadi_int i) {{
    switch (i) {{
        case 0: return {symbol}_s0; case 1: return {symbol}_s1; case 2: return {symbol}_s2; default: return 0;
    }}
}}
const casadi_int* {symbol}_sparsity_out(casadi_int i) {{ return i == 0 ? {symbol}_s0 : 0; }}
int {symbol}_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w) {{
    if (sz_arg) *sz_arg = 3;
    if (sz_res) *sz_res = 1;
    if (sz_iw) *sz_iw = 0;
    if (sz_w) *sz_w = 0;
    return 0;
}}
"""


def enabled() -> bool:
    return os.environ.get(DISABLE_VARIABLE, "1") != "0" and not compiling_disabled()


@dataclass(frozen=True)
class VectorStep:
    """A compiled vector step: ``blocks[w - 1]`` is the CasADi external over one block of ``w`` gliders,
    ``w`` = 1 .. ``lanes`` (the same code: a narrower block pads its lanes; exact ones skip their libm calls)."""

    blocks: tuple[ca.Function, ...]
    library: str
    name: str
    target: Target
    n_state: int
    n_command: int
    n_air: int
    exact: bool = False

    @property
    def lanes(self) -> int:
        return self.target.lanes

    def mapped(self, n: int, threads: int = 1, single: ca.Function | None = None) -> ca.Function:
        """``(state, command, air) -> next_state`` over ``n`` >= 1 gliders (columns): whole blocks over
        ``threads`` threads, then one narrower block for the rest. ``single``: the scalar step (exact lanes
        only, whose numbers are its bits) for a last single glider, which 8 lanes would fly slower."""
        if n < 1:
            raise ValueError(f"n must be at least 1, got {n}")
        return _mapped(self, n, max(1, threads), single if self.exact else None)


def compile_vector(function: ca.Function, substeps: int = 1, target: Target | str | None = None,
                   exact: bool = False) -> VectorStep | None:
    """``substeps`` repetitions of the SX Function ``function(state, command, air) -> next_state`` over one
    block of gliders in vector lanes, compiled (cached); None where it cannot be built here (module
    docstring). ``target``: a :class:`Target` or its name (default: the widest this CPU runs)."""
    if not enabled():
        return None
    chosen = target if isinstance(target, Target) else detect_target(target)
    if chosen is None:
        return None
    return _compiled(function, substeps, chosen, exact)


@functools.lru_cache(maxsize=32)
def _compiled(function: ca.Function, substeps: int, target: Target, exact: bool) -> VectorStep | None:
    cc = compiler()
    if cc is None:
        return None
    name = f"vstep_{target.name}" + ("_exact" if exact else "")
    try:
        text = source(function, substeps, name, target, exact)
    except Unsupported as error:
        log.info("no vector step for %s: %s", function.name(), error)
        return None
    flags = (*BASE_FLAGS, *target.flags)
    library = cached_library(text.encode(), name, flags, cc)
    if library is None:
        return None
    blocks = tuple(ca.external(f"{name}_{width}", str(library)) for width in range(1, target.lanes + 1))
    return VectorStep(blocks, str(library), name, target, function.nnz_in(0), function.nnz_in(1),
                      function.nnz_in(2), exact)


def vector_step(plant: Plant, target: Target | str | None = None, exact: bool = False) -> VectorStep | None:
    """The plant's ``step`` (its ``substeps`` RK4 sub-steps, command and air held) over one block of gliders
    in vector lanes; None where it cannot be built here."""
    return compile_vector(plant.substep, plant.substeps, target, exact)


@functools.lru_cache(maxsize=64)
def _mapped(vector: VectorStep, n: int, threads: int, single: ca.Function | None = None) -> ca.Function:
    whole, rest = divmod(n, vector.lanes)
    threads = min(threads, whole)
    state = ca.MX.sym("state", vector.n_state, n)
    command = ca.MX.sym("command", vector.n_command, n)
    air = ca.MX.sym("air", vector.n_air, n)
    parts = []
    if whole:
        full = vector.blocks[-1]
        mapped = full.map(whole, "thread", threads) if threads > 1 else full.map(whole)
        columns = slice(0, whole * vector.lanes)
        parts.append(mapped(state[:, columns], command[:, columns], air[:, columns]))
    if rest:  # the last gliders: one narrower block (one glider in exact lanes: ``single``, the same bits)
        block = single if rest == 1 and vector.exact and single is not None else vector.blocks[rest - 1]
        columns = slice(whole * vector.lanes, n)
        parts.append(block(state[:, columns], command[:, columns], air[:, columns]))
    name = f"vector_{vector.target.name}{'_exact' if vector.exact else ''}_{n}" \
        + (f"_threadmap{threads}" if threads > 1 else "")
    return ca.Function(name, [state, command, air], [ca.horzcat(*parts)],
                       ["state", "command", "air"], ["next_state"])


def batch_step(plant: Plant, n: int, threads: int | None = None, target: Target | str | None = None,
               exact: bool = False) -> ca.Function | None:
    """``plant.step`` over ``n`` gliders (columns) in vector lanes, threaded over ``threads`` (default: the
    cores this process may use) whole blocks; ``exact``: the scalar libm's transcendentals (the numbers
    are ``plant.native_step``'s bits); None where no vector step can be built here."""
    vector = vector_step(plant, target, exact) if n >= 1 else None
    if vector is None:
        return None
    if threads is None:
        from soarbench.model.plant import available_cores
        threads = available_cores()
    return vector.mapped(n, threads, plant.native_step if exact else None)


class Buffered:
    """``function(*inputs) -> output`` on numpy arrays through a CasADi ``FunctionBuffer``: no ``DM`` made or
    read per call (module docstring). ``function``: dense inputs and one dense output (a batch step:
    ``(state, command, air) -> next_state`` over n columns; the batched readings too).

    Each call copies its arguments into this object's arrays (C-contiguous columns x rows: CasADi's
    column-major rows x columns), runs the compiled code on them and returns a new ``(rows, columns)``
    float64 array, the Function's own result bit for bit. An argument is anything numpy converts to
    float64 and broadcasts to its input's shape, as CasADi's call takes it: a 1-D array is a column (one
    glider's state at n = 1; a row where the input has one row), a column is repeated across the gliders
    (one air for all). One call at a time (a lock): the arrays are this object's.
    """

    def __init__(self, function: ca.Function) -> None:
        if function.n_out() != 1:
            raise ValueError(f"{function.name()}: Buffered calls a Function with one output, not {function.n_out()}")
        for kind, count, sparsity in (("input", function.n_in(), function.sparsity_in),
                                      ("output", 1, function.sparsity_out)):
            for i in range(count):
                if not sparsity(i).is_dense():
                    raise ValueError(f"{function.name()}: {kind} {i} is not dense")
        self.function = function
        self.shapes = tuple((function.size1_in(i), function.size2_in(i)) for i in range(function.n_in()))
        self.shape_out = (function.size1_out(0), function.size2_out(0))
        # column-major rows x columns = C-order columns x rows; the .T views are the (rows, columns) arrays
        self._inputs = tuple(np.zeros((columns, rows)) for rows, columns in self.shapes)
        self._output = np.zeros(self.shape_out[::-1])
        self._views = tuple(array.T for array in self._inputs)
        buffer: Any  # casadi's hints want a size the SWIG wrapper takes from the buffer itself
        buffer, self._call = function.buffer()
        self._buffer = buffer  # kept: the call holds only its address
        for i, array in enumerate(self._inputs):
            buffer.set_arg(i, array.data)
        buffer.set_res(0, self._output.data)
        self._lock = threading.Lock()

    def __call__(self, *inputs: Any) -> np.ndarray:
        if len(inputs) != len(self.shapes):
            raise TypeError(f"{self.function.name()} takes {len(self.shapes)} arguments, got {len(inputs)}")
        with self._lock:
            for i, (view, value) in enumerate(zip(self._views, inputs, strict=True)):
                value = np.asarray(value, dtype=float)
                if value.ndim == 1:  # a column, as CasADi reads it; a row where the input is one row
                    value = value[None, :] if view.shape[0] == 1 and value.size == view.shape[1] else value[:, None]
                try:
                    np.copyto(view, value)
                except ValueError:
                    raise ValueError(f"{self.function.name()}: argument {i} has shape {value.shape}, the"
                                     f" Function takes {view.shape}") from None
            self._call()
            if self._buffer.ret() != 0:
                raise RuntimeError(f"{self.function.name()} failed (return code {self._buffer.ret()})")
            return self._output.T.copy()

    def name(self) -> str:
        return self.function.name()

    def __repr__(self) -> str:
        return f"Buffered({self.function.name()}: {', '.join(f'{r}x{c}' for r, c in self.shapes)})"

    # no state a caller sees (scratch arrays, a lock): a copy is this object; a pickle is its Function's
    def __copy__(self) -> Buffered:
        return self

    def __deepcopy__(self, memo: dict) -> Buffered:
        return self

    def __reduce__(self) -> tuple:
        return buffered, (self.function,)


@functools.lru_cache(maxsize=64)
def buffered(function: ca.Function) -> Buffered:
    """The :class:`Buffered` call of ``function``, one per Function (its calls take turns)."""
    return Buffered(function)
