"""Native code of the plant: bit-identical to CasADi's virtual machine, built once per source, even when
several processes ask for it at the same moment."""

from __future__ import annotations

import multiprocessing
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from soarbench.atmosphere import Air, BellThermal
from soarbench.model.compiled import cached_library, compile_function, compiler
from soarbench.model.plant import initial_state, make_plant

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")
SOURCE = b"double soarbench_test_twice(double x) { return 2.0 * x; }\n"


def _counting_compiler(tmp_path: Path) -> tuple[str, Path]:
    """A ``cc`` that records each call, waits a moment (so callers overlap), then runs the real one."""
    calls = tmp_path / "calls"
    script = tmp_path / "cc"
    script.write_text(f"#!/bin/sh\necho x >> {calls}\nsleep 1\nexec {compiler()} \"$@\"\n")
    script.chmod(script.stat().st_mode | stat.S_IEXEC)
    return str(script), calls


def _build(cache: str, cc: str, queue) -> None:
    os.environ["SOARBENCH_CACHE"] = cache
    queue.put(str(cached_library(SOURCE, "twice", ("-O2", "-fPIC", "-shared"), cc)))


@needs_cc
def test_the_compiled_step_is_bit_identical_to_the_virtual_machine(tmp_path, monkeypatch):
    monkeypatch.setenv("SOARBENCH_CACHE", str(tmp_path))
    air = Air((BellThermal(w_max=4.0, radius=50.0),))
    for fidelity in ("sixdof", "pointmass"):
        plant = make_plant(fidelity, air)
        native = compile_function(plant.step)
        assert native is not plant.step  # really the shared library
        rng = np.random.default_rng(1)
        state = initial_state(plant, air, -40.0, 10.0, 100.0, 9.0)
        for _ in range(5):
            command = rng.uniform([-0.2, -0.8], [0.1, 0.8])
            expected = np.asarray(plant.step(state, command, air.parameter_vector())).ravel()
            got = np.asarray(native(state, command, air.parameter_vector())).ravel()
            assert np.array_equal(got.view(np.uint64), expected.view(np.uint64))
            state = expected


@pytest.mark.slow
@needs_cc
def test_processes_asking_at_once_compile_once(tmp_path):
    cc, calls = _counting_compiler(tmp_path)
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    builders = [context.Process(target=_build, args=(str(tmp_path / "cache"), cc, queue)) for _ in range(3)]
    for process in builders:
        process.start()
    paths = {queue.get(timeout=120) for _ in builders}
    for process in builders:
        process.join(60)
    assert len(paths) == 1 and Path(paths.pop()).is_file()
    assert calls.read_text().count("x") == 1


@needs_cc
def test_a_changed_source_is_a_new_library_and_a_failed_compile_keeps_the_virtual_machine(tmp_path,
                                                                                          monkeypatch):
    monkeypatch.setenv("SOARBENCH_CACHE", str(tmp_path))
    flags = ("-O2", "-fPIC", "-shared")
    first = cached_library(SOURCE, "twice", flags, compiler())
    changed = cached_library(SOURCE.replace(b"2.0", b"3.0"), "twice", flags, compiler())
    assert first != changed and first.is_file() and changed.is_file()
    assert cached_library(b"this is not C", "broken", flags, compiler()) is None
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr("soarbench.model.compiled.shutil.which", lambda name: None)
    x = ca.SX.sym("x")
    function = ca.Function("double_it", [x], [2 * x])
    assert compile_function(function) is function


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or shutil.which("taskset") is None,
                    reason="needs Linux's CPU affinity and taskset")
def test_the_batched_plant_threads_by_the_affinity_mask_not_the_machines_cores():
    probe = ("from soarbench.model.plant import available_cores, make_plant; import os;"
             " p = make_plant('pointmass'); f = p.batch_step(64);"
             " print(available_cores(), os.cpu_count(), f.name())")
    pinned = subprocess.run(["taskset", "-c", "0", sys.executable, "-c", probe], capture_output=True, text=True,
                            check=True, timeout=600).stdout.split()
    assert pinned[0] == "1"  # one core allowed, whatever os.cpu_count() says
    assert "threadmap" not in pinned[2], pinned  # a plain map over the gliders, not a threaded one
