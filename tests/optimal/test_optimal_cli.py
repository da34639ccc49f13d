"""`soarbench optimal` as a user runs it (issue 28, item 12): an estimate and IPOPT's progress per solve,
no false OpenMP warnings, a ``--scenario`` filter, and a summary that says what it did.

Solves here are of an 8 s flight (8 nodes, ~17 IPOPT iterations): the smallest that shows a progress
line. Its 8-node interface NLP is the air structure (one bell thermal) and horizon of
tests/optimal/test_references.py's INFEASIBLE flight, so the serial library is shared with it; the
-fopenmp one is compiled once (~1-2 min) and cached like every NLP.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from soarbench.suites import load_suite

SOARBENCH = str(Path(sys.executable).with_name("soarbench"))  # the installed command, beside this python

EIGHT_SECONDS = """
[suite]
name = "tiny8"

[[scenario]]
name = "eight-seconds"
x = -40.0
y = -10.0
h = 100.0
horizon = 8
seeds = [0]

[[scenario.air]]
kind = "bell_thermal"
w_max = 4.0
radius = 50.0
"""

PROGRESS = re.compile(r"^optimal-interface eight-seconds: start 1/1 \(.+\), iteration (\d+): NLP energy gain"
                      r" [+-]\d+\.\d J/kg, \d+ s$")


def soarbench(*args, **env):
    return subprocess.run([SOARBENCH, *args], capture_output=True, text=True, timeout=900, check=False,
                          env={**os.environ, **env})


def solve_eight_seconds(tmp_path, *options, **env):
    suite = tmp_path / "tiny8.toml"
    suite.write_text(EIGHT_SECONDS)
    return soarbench("optimal", "--suite", str(suite), "--reference", "optimal-interface", "--starts", "1",
                     "--shipped", "none", "--results", str(tmp_path / "r"), *options, **env)


def test_a_solve_prints_its_estimate_then_ipopt_progress_and_no_openmp_warning(tmp_path):
    # no global search: its best would be a start so near the optimum that IPOPT ends before 10 iterations
    result = solve_eight_seconds(tmp_path, "--openmp", "--search-budget", "0")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    estimate = next(i for i, line in enumerate(lines) if line.startswith("optimal-interface eight-seconds: estimate"))
    # the estimate names what it is made of: the starts, the iteration range, the nodes, the cost per node
    assert re.search(r"estimate \d+ s-\d+ s \(1 start x 15-300 IPOPT iterations x 8 nodes x", lines[estimate])
    assert "global search" not in result.stdout
    progress = [i for i, line in enumerate(lines) if PROGRESS.match(line)]
    assert progress and estimate < progress[0], result.stdout
    assert [int(PROGRESS.match(lines[i]).group(1)) for i in progress] == [10 * (k + 1) for k in range(len(progress))]
    ended = next(i for i, line in enumerate(lines) if "IPOPT Solve_Succeeded after" in line)
    assert progress[-1] < ended
    # the compiled -fopenmp C runs the nodes in threads: CasADi's 8 "falling back to serial" lines are not true
    assert "WITH_OPENMP" not in result.stderr + result.stdout
    assert "not in parallel" not in result.stderr + result.stdout


def test_where_the_nodes_really_run_serially_one_line_says_so(tmp_path):
    """Without compiling (CasADi's virtual machine, built without OpenMP) the nodes do run one after another."""
    result = solve_eight_seconds(tmp_path, "--openmp", "--search-budget", "200", SOARBENCH_NO_COMPILE="1")
    assert result.returncode == 0, result.stderr
    assert "WITH_OPENMP" not in result.stderr + result.stdout
    notes = [line for line in result.stderr.splitlines() if "not in parallel" in line]
    assert len(notes) == 1 and "virtual machine" in notes[0], result.stderr
    # the global search runs first: the estimate counts it, each search says what it found,
    # and its best flight is IPOPT's first start, one more than --starts 1
    assert re.search(r"\(2 starts x .*; first 2 global searches of 200 flights, ", result.stdout)
    assert re.search(r"global search orbit about thermal 0: \+\d+\.\d J/kg, \d+ flights", result.stdout)
    assert re.search(r"start 1/2 \(search-(orbit|segments)\)", result.stdout)


def test_scenario_takes_only_the_named_scenarios(tmp_path):
    names = [s.name for s in load_suite("paper-t2").scenarios]
    chosen = f"{names[1]}, {names[2]}"  # spaces around the comma are allowed
    result = soarbench("optimal", "--suite", "paper-t2", "--scenario", chosen, "--shipped-only",
                       "--results", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    with ResultStore(tmp_path / "r") as store:
        stored = {(r.scenario_name, r.controller) for r in store.records()}
    assert {name for name, _ in stored} == {names[1], names[2]}
    assert len(stored) == 6  # interface, airframe and steady circling of each


@pytest.mark.parametrize("value", ["no-such-scenario", "t2-start-ne,no-such-scenario", " , "])
def test_an_unknown_scenario_is_one_line_naming_the_suites_scenarios(tmp_path, value):
    result = soarbench("optimal", "--suite", "paper-t2", "--scenario", value, "--results", str(tmp_path / "r"))
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert "--scenario" in line and "Traceback" not in result.stderr
    assert all(s.name in line for s in load_suite("paper-t2").scenarios)
    if "no-such" in value:
        assert "'no-such-scenario'" in line and "'t2-start-ne'" not in line
    assert not (tmp_path / "r").exists()  # refused before anything is written


def test_shipped_only_says_it_solved_no_nlp_and_computed_the_circling_limits(tmp_path):
    result = soarbench("optimal", "--suite", "paper-t2", "--shipped-only", "--results", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    (summary,) = [line for line in result.stdout.splitlines() if "shipped (re-flown and checked)" in line]
    assert not re.search(r"\d+ (interface or airframe NLPs? )?solved", summary), summary
    assert "no interface or airframe NLP solved (--shipped-only)" in summary
    assert "8 shipped" in summary and "4 steady-circling climbs computed" in summary
