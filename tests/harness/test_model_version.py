"""A stored row of another model version is never reused: the model version is part of the scenario's digest."""

from __future__ import annotations

import soarbench.scenarios
from soarbench.harness.executors import pending_tasks, run_tasks
from soarbench.harness.runner import EpisodeTask
from soarbench.harness.store import ResultStore
from soarbench.model.airframe import MODEL_VERSION
from soarbench.suites import load_suite


def test_the_digest_carries_the_model_version(monkeypatch):
    scenario = load_suite("paper-t2").scenarios[0]
    now = scenario.digest()
    monkeypatch.setattr(soarbench.scenarios, "MODEL_VERSION", "1")
    assert scenario.digest() != now
    monkeypatch.setattr(soarbench.scenarios, "MODEL_VERSION", MODEL_VERSION)
    assert scenario.digest() == now


def test_a_row_flown_by_model_v1_is_not_reused_by_v2(tmp_path, monkeypatch):
    scenario = load_suite("paper-t2").scenarios[0]
    scenario = type(scenario)(**{**scenario.__dict__, "horizon": 3.0})  # 3 s: cheap
    tasks = [EpisodeTask("paper-t2", scenario, "wings-level", 0, "pointmass")]
    store = ResultStore(tmp_path / "results.sqlite")
    monkeypatch.setattr(soarbench.scenarios, "MODEL_VERSION", "1")
    run_tasks(tasks, store, executor="inline")  # the patch lives in this process
    assert pending_tasks(tasks, store) == []  # resume within one model version
    monkeypatch.setattr(soarbench.scenarios, "MODEL_VERSION", MODEL_VERSION)
    assert pending_tasks(tasks, store) == tasks  # v2 flies it again
    run_tasks(tasks, store, executor="inline")  # the patch lives in this process
    digests = {record.scenario_digest for record in store.records()}
    assert len(digests) == 2 and scenario.digest() in digests

