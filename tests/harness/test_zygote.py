"""The worker's zygote (soarbench.harness.host.zygote): it forks each controller host with numpy (and the
libraries earlier hosts loaded) imported, runs no controller's code, and its hosts are the worker's children,
contained as spawned ones are."""

import os
import sys

import pytest

from soarbench.harness import host as host_module
from soarbench.harness.host import HostedController, Zygote, descendants
from soarbench.harness.workers import run_isolated

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the zygote is Linux's")
OBSERVATION = [0.0] * 15
SCENARIO = (100.0, 10.0, 5.0, 40.0, 0.0, 0.0, 100.0, 10.0, 0.0, 0.0, 0.0)


def _parent_of(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as handle:
        return int(handle.read().rsplit(")", 1)[1].split()[1])


def _command(spec: str, zygote: Zygote | None) -> tuple[tuple[float, float], int, bool]:
    host = HostedController(spec, 120.0, reaper=True, zygote=zygote)
    try:
        host.reset(SCENARIO, {}, 60.0, 120.0)
        command, _ = host.act(OBSERVATION, 60.0, 120.0, 0.0)
        forked = isinstance(host.process, host_module._Adopted)
        return command, _parent_of(host.process.pid), forked
    finally:
        host.close()


def _hosts_of_one_zygote(_item):
    from soarbench.harness.runner import zygote_for

    zygote = zygote_for(())
    fresh = _command("tests.harness.zygote_reporter:Reports", zygote)
    marked = _command("tests.harness.zygote_marker:Marks", zygote)
    _command("td3", zygote)  # its host loads torch: the zygote learns it
    after = _command("tests.harness.zygote_reporter:Reports", zygote)
    left = [pid for pid in descendants(os.getpid()) if pid != zygote.pid]
    return {"worker": os.getpid(), "zygote": zygote.pid, "learnt": sorted(zygote.libraries), "left": left,
            "fresh": fresh, "marked": marked, "after": after}


def test_hosts_are_forked_children_of_the_worker_and_inherit_no_controller_code():
    results = []
    run_isolated([0], _hosts_of_one_zygote, results.append, jobs=1)
    (result,) = results
    for name in ("fresh", "marked", "after"):
        command, parent, forked = result[name]
        assert forked and parent == result["worker"], name  # reparented to the worker, not the zygote's
    assert tuple(result["fresh"][0]) == (0.0, 0.0)  # no torch, no mark yet
    assert {"numpy", "torch"} <= set(result["learnt"])
    # torch came with the fork; the marker's module, built in the host before, left nothing behind
    assert tuple(result["after"][0]) == (1.0, 0.0)
    assert result["left"] == []  # every host ended with its episode; only the zygote stays


def _spawned_when_the_zygote_is_gone(_item):
    zygote = Zygote(())
    zygote.process.kill()
    zygote.process.wait()
    command, parent, forked = _command("tests.harness.zygote_reporter:Reports", zygote)
    return {"forked": forked, "parent": parent, "worker": os.getpid(), "command": command}


def _open_files(_item):
    from soarbench.harness.runner import zygote_for

    return {"forked": _command("tests.harness.zygote_reporter:OpenFiles", zygote_for(())),
            "spawned": _command("tests.harness.zygote_reporter:OpenFiles", None)}


def test_a_dead_zygote_falls_back_to_a_spawned_host():
    results = []
    run_isolated([0], _spawned_when_the_zygote_is_gone, results.append, jobs=1)
    (result,) = results
    assert not result["forked"] and result["parent"] == result["worker"]
    assert tuple(result["command"]) == (0.0, 0.0)


def test_a_forked_host_holds_no_descriptor_a_spawned_one_does_not():
    """The zygote's socket to the worker and the pipe ends it was handed are closed in the host (a socket it
    inherited would pass the socket filter, which refuses only sockets made after it)."""
    results = []
    run_isolated([0], _open_files, results.append, jobs=1)
    (result,) = results
    assert result["forked"][2] and not result["spawned"][2]
    assert result["forked"][0] == result["spawned"][0]


REPORTER = '''import sys


class Reports:
    name = "reports torch"

    def __init__(self):
        self.torch = "torch" in sys.modules

    def reset(self, scenario, seed):
        pass

    def act(self, observation):
        return (0.05 if self.torch else 0.0), 0.0
'''


def test_the_zygote_imports_what_the_runs_controllers_load_before_its_first_host(tmp_path, monkeypatch):
    """td3's build before the run (describe) loads torch: each worker's zygote imports it before the first
    host, so even a controller flown before td3 is forked with torch imported (its command says so)."""
    from soarbench.atmosphere import Air, BellThermal
    from soarbench.harness.executors import run_tasks
    from soarbench.harness.runner import EpisodeTask
    from soarbench.harness.store import ResultStore
    from soarbench.scenarios import Scenario

    (tmp_path / "aa_zygote_reporter.py").write_text(REPORTER)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario = Scenario("zygote", air=Air((BellThermal(),)), horizon=3.0)
    spec = "aa_zygote_reporter:Reports"  # flown first: the episodes run in the order of the specs
    tasks = [EpisodeTask("zygote", scenario, controller, 0, "pointmass") for controller in (spec, "td3")]
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_tasks(tasks, store, jobs=1)
        records = store.records(with_trajectories=True)
    assert [r.status for r in records] == ["ok", "ok"], [r.message for r in records]
    (reporter,) = [r for r in records if r.controller != "td3"]
    flown = [pitch for pitch in reporter.trajectory["pitch_cmd"] if pitch == pitch]  # the first row has none (NaN)
    assert flown and flown[0] == pytest.approx(0.05)
