"""No controller can kill, hang or poison a run.

Every hostile controller of ``faulty_controllers`` flies beside a well-behaved one through the real CLI,
with one and with two workers, one episode each (the retry test flies two starts). Each time: the run
finishes with exit 0, only the hostile controllers' episodes fail (each with its own status and a message
that says what happened), the good one's are all ``ok``, and no process of the run is left behind
(workers, threads, the children a controller started). No assertion is about how long anything took:
the hangs sleep for days against a budget of 0.05 s.
"""

import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from soarbench.harness.store import ResultStore
from tests.harness import faulty_controllers

REPO = Path(__file__).resolve().parents[2]
HELPERS = "tests.harness.faulty_controllers"

# controller -> (status, words its message must contain)
EXPECTED = {
    "ExitsThree": ("controller_error", "SystemExit: 3"),
    "HardExit": ("controller_crashed", "exited with code 1"),
    "Segfaults": ("controller_crashed", "SIGSEGV"),
    "NativeHang": ("timeout", "act at t = 2 s"),
    "PythonLoop": ("timeout", "decision budget of 0.05 s"),
    "SleepsInReset": ("timeout", "reset"),
    "LeavesThread": ("controller_error", "thread"),
    "LeavesChild": ("controller_error", "child process"),
    "RaisesKeyboardInterrupt": ("controller_error", "KeyboardInterrupt"),
    "Circling": ("ok", ""),
}

SUITE = """
[suite]
name = "hostile"

[suite.defaults]
horizon = 6

[[suite.defaults.air]]
kind = "bell_thermal"

[[scenario]]
name = "short"
"""
# a second start: a scenario without turbulence flies once whatever its seeds say, so two episodes of one
# controller need two scenarios
SECOND = """
[[scenario]]
name = "short-far"
x = -80.0
"""


def _processes_with(marker: str) -> list[int]:
    """Processes whose environment carries ``marker`` (everything the run started inherits it)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            environ = Path(f"/proc/{entry}/environ").read_bytes()
            state = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker.encode() in environ and state != "Z":
            found.append(int(entry))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("jobs", [1, 2])
def test_hostile_controllers_end_only_their_own_episodes(tmp_path, jobs):
    suite = tmp_path / "hostile.toml"
    # one episode each: each hang costs its watchdog's grace of wall time (1.5 s in act, 3.5 s in reset)
    suite.write_text(SUITE)
    results = tmp_path / "results.sqlite"
    marker = f"SOARBENCH_TEST_MARK={uuid.uuid4().hex}"
    (tmp_path / "host-writable").mkdir()  # the one folder of the test's the controllers may write
    pids = tmp_path / "host-writable" / "pids.txt"
    env = dict(os.environ, SOARBENCH_TEST_MARK=marker.split("=", 1)[1], SOARBENCH_TEST_PIDS=str(pids),
               SOARBENCH_HOST_WRITABLE=str(tmp_path / "host-writable"))
    controllers = ",".join(f"{HELPERS}:{name}" for name in EXPECTED)
    run = subprocess.run(
        [sys.executable, "-m", "soarbench.cli", "run", "--suite", str(suite), "--controller", controllers,
         "--results", str(results), "--fidelity", "pointmass", "--time-budget", "0.05", "-j", str(jobs)],
        capture_output=True, text=True, cwd=REPO, env=env, timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Traceback" not in run.stderr, run.stderr[-3000:]
    with ResultStore(results) as store:
        records = store.records()
    assert len(records) == len(EXPECTED)  # every episode has its row
    declared = {getattr(faulty_controllers, name).name: name for name in EXPECTED}  # records carry declared names
    for record in records:
        name = declared[record.controller]
        status, words = EXPECTED[name]
        assert record.status == status, (name, record.status, record.message)
        assert words in (record.message or ""), (name, record.message)
        assert "\n" not in (record.message or "")
    # nothing of the run is still running: no worker, no thread's process, no controller's child
    deadline = time.monotonic() + 10
    while _processes_with(marker) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes_with(marker) == []
    for pid in map(int, pids.read_text().split()):
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_retry_failed_flies_failed_rows_again_and_a_rerun_without_it_does_not(tmp_path):
    suite = tmp_path / "hostile.toml"
    suite.write_text(SUITE + SECOND)
    results = tmp_path / "results.sqlite"
    base = [sys.executable, "-m", "soarbench.cli", "run", "--suite", str(suite), "--controller",
            f"{HELPERS}:HardExit,{HELPERS}:Circling", "--results", str(results), "--fidelity", "pointmass"]
    subprocess.run(base, check=True, capture_output=True, cwd=REPO)
    rerun = subprocess.run(base, check=True, capture_output=True, text=True, cwd=REPO)
    assert "0 episodes flown" in rerun.stdout
    retried = subprocess.run([*base, "--retry-failed"], check=True, capture_output=True, text=True, cwd=REPO)
    assert "2 episodes flown" in retried.stdout and "2 stored failures flown again" in retried.stdout
    with ResultStore(results) as store:
        records = store.records()
    assert len(records) == 4 and len({r.key for r in records}) == 4  # replaced, never duplicated


def test_an_infrastructure_error_is_never_the_controllers_and_a_rerun_flies_it_again(tmp_path):
    """A worker dying in soarbench's own code (a truncated library: SIGBUS) is an infrastructure error,
    never the controller's, and a rerun flies that episode again."""
    from soarbench.atmosphere import Air, BellThermal
    from soarbench.harness.executors import failure_record, identified, run_tasks
    from soarbench.harness.runner import EpisodeTask
    from soarbench.harness.workers import WorkerFailure
    from soarbench.scenarios import Scenario

    [task] = identified([EpisodeTask("t", Scenario("short", air=Air((BellThermal(),)), horizon=3.0),
                                     f"{HELPERS}:Circling", 0, "pointmass")])
    died = failure_record(task, "1", False, WorkerFailure("crashed", "sim", 0.0, "the worker died of signal SIGBUS"))
    assert died.status == "infrastructure_error" and "not the controller" in died.message
    in_act = failure_record(task, "1", False, WorkerFailure("crashed", "act", 2.0, "the worker died of signal SIGBUS"))
    assert in_act.status == "controller_crashed"
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.write([died])
        summary = run_tasks([task], store, executor="inline")
        assert summary.flown == 1 and summary.retried == 1
        [record] = store.records()
    assert record.status == "ok"
