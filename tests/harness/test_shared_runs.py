"""Runs sharing one store fly each episode once (a lease per episode), through the command."""

from __future__ import annotations

import re
import sqlite3
import subprocess

import pytest

from soarbench.harness.records import EpisodeKey
from soarbench.harness.store import ResultStore
from tests.harness.test_clean_ends import _long_suite
from tests.test_readme import installed_soarbench


@pytest.mark.slow
def test_concurrent_runs_on_one_store_fly_each_episode_once(tmp_path):
    suite = _long_suite(tmp_path)  # 60 flights of 400 s
    store = tmp_path / "shared.sqlite"
    with ResultStore(store):
        pass  # made once, so the runs race for episodes, not for creating the file
    command = [installed_soarbench(), "run", "--suite", str(suite), "--controller", "wings-level",
               "--results", str(store)]
    runs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outputs = [run.communicate(timeout=600) for run in runs]
    assert [run.returncode for run in runs] == [0, 0, 0], [err for _, err in outputs]
    flown = [int(re.search(r"(\d+) episodes flown", out).group(1)) for out, _ in outputs]
    assert sum(flown) == 60, flown  # each of the 60 once, not once per run
    with sqlite3.connect(store) as conn:
        assert conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0] == 60
        assert conn.execute("SELECT COUNT(*) FROM leases").fetchone()[0] == 0  # all given back
    conn.close()


def test_a_lease_of_a_dead_process_is_taken_over(tmp_path):
    key = EpisodeKey("digest", "wings-level", "1", 0, "sixdof", "tiny")
    with ResultStore(tmp_path / "s.sqlite") as store:
        # a pid above the kernel's pid_max (2**22 at most): no process holds it
        store._conn.execute("INSERT INTO leases VALUES (?, ?, ?, 0)",
                            ('["digest","wings-level","1",0,"sixdof","tiny"]', 2**22 + 7, store._host))
        assert store.claim([key]) == [key]  # the holder is gone: taken over
        with ResultStore(tmp_path / "s.sqlite") as other:
            assert other.claim([key]) == []  # held by this live process
        store.release(key)
        assert store.leases() == {}
