"""Which optimisation level an NLP's generated C is built at: -O0 only where one function is huge."""

from __future__ import annotations

from soarbench.optimal._compile import LARGE_FUNCTION_BYTES, largest_function_bytes, nlp_compiler_flags


def _source(*body_bytes: int) -> bytes:
    """A file laid out as CasADi writes one: a preamble, then functions one after another."""
    parts = [b"#include <math.h>\nstatic const casadi_int casadi_s0[3] = {1, 1, 1};\n"]
    for i, size in enumerate(body_bytes):
        head = f"static int casadi_f{i}(const casadi_real** arg, casadi_real** res) {{\n".encode()
        parts.append(head + b" " * (size - len(head) - 2) + b"}\n")
    return b"".join(parts)


def test_the_largest_function_is_measured_not_the_file():
    assert largest_function_bytes(_source(100, 5000, 300)) == 5000
    # many small functions (a thermal's NLP, or the called-wind Dryden one) stay at -O1 however long the file
    many = _source(*[LARGE_FUNCTION_BYTES // 4] * 8)
    assert len(many) > LARGE_FUNCTION_BYTES
    assert nlp_compiler_flags(many)[0] == "-O1"
    # one function past the limit (a written-out Dryden Hessian) is built at -O0, with OpenMP if asked
    huge = _source(1000, LARGE_FUNCTION_BYTES + 1)
    assert nlp_compiler_flags(huge)[0] == "-O0"
    assert nlp_compiler_flags(huge, openmp=True)[-1] == "-fopenmp"


def test_a_source_without_functions_counts_as_one():
    assert largest_function_bytes(b"int x;\n") == len(b"int x;\n")
