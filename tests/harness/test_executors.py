"""Executors and resume: the same records whatever the executor or worker count; kill -9 then rerun."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from soarbench.atmosphere import Air, BellThermal, DrydenTurbulence
from soarbench.harness.executors import run_tasks
from soarbench.harness.runner import TIMING_METRICS, EpisodeTask
from soarbench.harness.store import ResultStore
from soarbench.scenarios import Scenario, StartState

CONTROLLERS = ("fixed-attitude", "wings-level", "tests.harness.faulty_controllers:Raises")


def _tasks():
    thermal = Scenario("thermal", air=Air((BellThermal(),)), start=StartState(), horizon=40.0)
    gusty = Scenario("gusty", air=Air((BellThermal(w_max=3.0), DrydenTurbulence())), horizon=40.0)
    return [EpisodeTask("exec", s, c, seed, "pointmass")
            for s in (thermal, gusty) for c in CONTROLLERS for seed in (0, 1)]


def _comparable(store: ResultStore):
    rows = []
    for r in store.records(with_trajectories=True):
        metrics = {k: v for k, v in r.metrics.items() if k not in TIMING_METRICS}
        rows.append((r.key, r.status, r.end_reason, r.message, repr(sorted(metrics.items())),
                     repr(sorted(r.trajectory.items()))))
    return rows


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    path = tmp_path_factory.mktemp("serial") / "r.sqlite"
    with ResultStore(path) as store:
        summary = run_tasks(_tasks(), store, jobs=1)
        assert summary.flown == len(_tasks()) and summary.errors == 4
        return _comparable(store)


@pytest.mark.slow
def test_two_workers_match_one(serial_rows, tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_tasks(_tasks(), store, jobs=2)
        assert _comparable(store) == serial_rows


@pytest.mark.slow  # starts a local Ray cluster: ~30 s
def test_ray_matches_local(serial_rows, tmp_path):
    pytest.importorskip("ray")
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_tasks(_tasks(), store, jobs=2, executor="ray")
        assert _comparable(store) == serial_rows


@pytest.mark.slow
def test_rerun_skips_stored_episodes(serial_rows, tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_tasks(_tasks()[:5], store)
        summary = run_tasks(_tasks(), store)
        assert summary.skipped == 5 and summary.flown == len(_tasks()) - 5
        assert _comparable(store) == serial_rows


def _until_stored(child: subprocess.Popen, results: Path, count: int) -> bool:
    """Poll until ``count`` episodes are in ``results`` (True) or the run ended (False). No deadline but a hang
    guard of 10 min: a slow or busy machine only waits longer (the old 120 s deadline could kill a slow
    run before it had stored anything)."""
    database, hung = results / "results.sqlite", time.monotonic() + 600
    while child.poll() is None and time.monotonic() < hung:
        time.sleep(0.2)
        if database.exists():
            with ResultStore(results) as store:
                if len(store.keys()) >= count:
                    return True
    return False


@pytest.mark.slow
def test_kill_9_then_rerun_gives_the_uninterrupted_rows(tmp_path):
    results = tmp_path / "results"
    suite = Path(__file__).with_name("slow_suite.toml")
    command = [sys.executable, "-m", "soarbench.cli", "run", "--suite", str(suite),
               "--controller", "fixed-attitude,wings-level", "--results", str(results),
               "--fidelity", "sixdof"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    # wait until some, but not all, episodes are stored, then kill without warning
    assert _until_stored(child, results, 3), "the run ended (or hung for 10 min) before it could be killed"
    child.send_signal(signal.SIGKILL)
    child.wait()
    with ResultStore(results) as store:
        interrupted = len(store.keys())
    assert 0 < interrupted
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env=env)
    fresh = tmp_path / "fresh"
    subprocess.run([*command[:-4], "--results", str(fresh), "--fidelity", "sixdof"], check=True,
                   stdout=subprocess.DEVNULL, env=env)
    with ResultStore(results) as resumed, ResultStore(fresh) as uninterrupted:
        assert _comparable(resumed) == _comparable(uninterrupted)
        keys = [r.key for r in resumed.records()]
        assert len(keys) == len(set(keys))


@pytest.mark.slow
def test_sigterm_stops_the_worker_processes_and_keeps_what_was_stored(tmp_path):
    results = tmp_path / "results"
    suite = Path(__file__).with_name("slow_suite.toml")
    command = [sys.executable, "-m", "soarbench.cli", "run", "--suite", str(suite),
               "--controller", "fixed-attitude,wings-level", "--results", str(results), "-j", "2"]
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # until the workers are flying and something is stored
    assert _until_stored(child, results, 1), "the run ended (or hung for 10 min) before it could be stopped"
    workers = subprocess.run(["pgrep", "-P", str(child.pid)], capture_output=True, text=True).stdout.split()
    assert workers, "the run should have worker processes"
    child.send_signal(signal.SIGTERM)
    child.wait(timeout=60)
    stderr = child.stderr.read()
    assert child.returncode == 130, stderr
    assert "Traceback" not in stderr
    time.sleep(1.0)
    alive = [pid for pid in workers if Path(f"/proc/{pid}").exists()
             and "Z" not in Path(f"/proc/{pid}/stat").read_text().split()[2]]
    assert not alive, f"workers still running after SIGTERM: {alive}"
    with ResultStore(results) as store:
        assert len(store.keys()) >= 1


def test_the_generic_executor_runs_every_item_and_a_dying_worker_is_one_line():
    """execute() with -j 2 (the optimal references' pool) runs in the isolated workers too."""
    from soarbench.harness.executors import execute
    from tests.harness.faulty_controllers import dies_on_three, square

    results = []
    execute(list(range(6)), square, results.append, jobs=2)
    assert sorted(results) == [0, 1, 4, 9, 16, 25]
    with pytest.raises(RuntimeError, match="exited with code 7"):
        execute(list(range(6)), dies_on_three, lambda result: None, jobs=2)
