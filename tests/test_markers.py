"""The ``slow`` marker: registered, and ``make test-fast``'s ``-m "not slow"`` leaves out the
modules of tests/conftest.py and the tests marked one by one, and nothing else of a module."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests import conftest

REPO = Path(__file__).resolve().parents[1]


def collected(*args: str) -> list[str]:
    done = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *args],
                          capture_output=True, text=True, cwd=REPO, timeout=600)
    assert done.returncode in (0, 5), done.stdout + done.stderr  # 5: every test deselected
    return [line for line in done.stdout.splitlines() if "::" in line]


def test_slow_is_a_registered_marker():
    done = subprocess.run([sys.executable, "-m", "pytest", "--markers", "-p", "no:cacheprovider"],
                          capture_output=True, text=True, cwd=REPO, timeout=120)
    assert re.search(r"^@pytest\.mark\.slow: ", done.stdout, re.M), done.stdout


def test_the_slow_modules_exist():
    assert {path.relative_to(conftest.TESTS).as_posix() for path in conftest._slow_paths()} == set(
        conftest.SLOW_MODULES)


@pytest.mark.slow  # two pytest collections in subprocesses
def test_not_slow_leaves_out_a_slow_module_and_the_single_slow_tests_only():
    solves = "tests/optimal/test_references.py"
    assert collected(solves) and not collected("-m", "not slow", solves)
    executors = "tests/harness/test_executors.py"
    every, fast = collected(executors), collected("-m", "not slow", executors)
    assert sorted(set(every) - set(fast)) == [
        f"{executors}::test_kill_9_then_rerun_gives_the_uninterrupted_rows",
        f"{executors}::test_ray_matches_local",
        f"{executors}::test_rerun_skips_stored_episodes",
        f"{executors}::test_sigterm_stops_the_worker_processes_and_keeps_what_was_stored",
        f"{executors}::test_two_workers_match_one"]


@pytest.mark.slow  # four pytest collections in subprocesses
@pytest.mark.parametrize("module", ["tests/optimal/test_compile.py", "tests/test_env.py"])
def test_a_module_that_is_not_slow_is_collected_whole(module):
    assert collected("-m", "not slow", module) == collected(module) != []
