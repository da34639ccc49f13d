"""An episode's worker and its controller host's main thread share one CPU (``HostedController.share_cpu``):
they take turns, so a reply wakes a thread on the same CPU. After the episode every thread of the host, and the
worker, has the CPUs it had before, threads the host started meanwhile included."""

from __future__ import annotations

import os
import sys

import pytest

from soarbench.harness.host import HostedController
from soarbench.harness.runner import BUILD_WALL_LIMIT_S

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                                reason="needs Linux's CPU affinity and two CPUs to choose from")

# a controller that starts a thread at its first act and says, in its pitch command, on how many CPUs its
# main thread may run (0.01 per CPU)
COUNTER = '''
import os
import threading
import time


class Counts:
    name = "counts-cpus"

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        if threading.active_count() == 1:
            threading.Thread(target=time.sleep, args=(30,), daemon=True).start()
        return 0.01 * len(os.sched_getaffinity(0)), 0.0
'''


def _host_threads(pid: int) -> list[int]:
    return [int(thread) for thread in os.listdir(f"/proc/{pid}/task")]


def test_share_cpu_puts_both_on_one_cpu_and_the_undo_frees_every_thread(tmp_path, monkeypatch):
    (tmp_path / "cpu_counter.py").write_text(COUNTER)
    monkeypatch.syspath_prepend(str(tmp_path))
    own = os.sched_getaffinity(0)
    host = HostedController("cpu_counter:Counts", BUILD_WALL_LIMIT_S)
    try:
        undo = host.share_cpu()
        shared = os.sched_getaffinity(0)
        assert len(shared) == 1 and shared <= own
        assert os.sched_getaffinity(host.process.pid) == shared
        host.reset((3.0, 20.0, 8.0, 30.0, 0.0, 0.0, 100.0, 10.0, 0.0, 0.0, 0.0), {}, 60.0, 60.0)
        command, _ = host.act([0.0] * 15, 60.0, 60.0, 0.0)
        assert command[0] == pytest.approx(0.01)  # the host's main thread saw one CPU
        assert len(_host_threads(host.process.pid)) >= 2  # it started a thread meanwhile, on that CPU
        undo()
        assert os.sched_getaffinity(0) == own
        assert all(os.sched_getaffinity(thread) == own for thread in _host_threads(host.process.pid))
        command, _ = host.act([0.0] * 15, 60.0, 60.0, 1.0)
        assert command[0] == pytest.approx(0.01 * len(own))
    finally:
        host.close()


def test_a_flown_episode_shares_one_cpu_and_leaves_the_worker_as_it_was(tmp_path, monkeypatch):
    from soarbench.atmosphere import Air, BellThermal
    from soarbench.harness.runner import EpisodeTask, run_episode
    from soarbench.scenarios import Scenario

    (tmp_path / "cpu_counter.py").write_text(COUNTER)
    monkeypatch.syspath_prepend(str(tmp_path))
    own = os.sched_getaffinity(0)
    scenario = Scenario("cpus", air=Air((BellThermal(),)), horizon=3.0)
    record = run_episode(EpisodeTask("cpus", scenario, "cpu_counter:Counts", 0, "pointmass"))
    assert record.status == "ok", record.message
    flown = [pitch for pitch in record.trajectory["pitch_cmd"] if pitch == pitch]  # the first row has none (NaN)
    assert flown and all(pitch == pytest.approx(0.01) for pitch in flown), flown
    assert os.sched_getaffinity(0) == own
    assert sys.modules.get("cpu_counter") is None  # flown in its host, never here
